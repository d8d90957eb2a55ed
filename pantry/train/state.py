"""What a training run is and whether it is finished, without torch.

`pantry reproduce` asks this of every run before it trains anything; importing
torch costs seconds on a loaded machine, so the up-to-date path reads only the
run folder's manifest (its content config and the fingerprints of the data it
trained on, written when the run committed) and never a checkpoint.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from pantry import keys
from pantry.config import TrainConfig
from pantry.dataset.reader import fingerprint
from pantry.errors import PantryError
from pantry.outputs import OLD_TAG, read_manifest, staging_path, strict_json

# Keys that change how a run is executed or shown, not what it computes.
NOT_CONTENT = (
    "out",
    "resume",
    "overwrite",
    "rerun",
    "rerun_url",
    "progress",
    "threads",
    "evaluate",
    "checkpoint_every",
    "stream",  # how the data is read, not what is read: the same tensors either way
)


def content_config(cfg: TrainConfig, drop: tuple[str, ...] = ()) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in NOT_CONTENT + drop}


def identity(cfg: TrainConfig) -> dict:
    """What a run is, for callers; metrics.json holds numbers only (DVC compares them across commits)."""
    return {"model": cfg.model.name, "seed": cfg.seed, "epochs": cfg.epochs, "split": cfg.split}


def checkpoint_sha256(run: str | Path) -> str:
    """sha256 of run folder `run`'s checkpoint file: names the exact weights an output used."""
    return hashlib.sha256((Path(run) / keys.CHECKPOINT_FILE).read_bytes()).hexdigest()


def untouched(cfg: TrainConfig) -> bool:
    """True when nothing of the run exists yet (no folder, no staging folder, no swap left
    over): plainly a new run, which `pantry reproduce` can tell without importing torch."""
    out = Path(cfg.out)
    return not (out.exists() or staging_path(out).exists() or out.with_name(f".{out.name}{OLD_TAG}").exists())


def finished(cfg: TrainConfig) -> bool:
    """True only when `cfg.out` plainly holds this very run, finished, on the data as it is now.

    A shortcut for `run_state(cfg) == "done"` that reads no checkpoint: it needs the
    manifest's config to equal this config exactly and its recorded fingerprints to
    equal the datasets' fingerprints now. Anything less certain (a staging folder, a
    run from before a config key existed, resume or overwrite asked for) answers
    False, and the caller asks `run_state`, which decides it in full.
    """
    out = Path(cfg.out)
    if (
        cfg.resume
        or cfg.overwrite
        or staging_path(out).exists()
        or out.with_name(f".{out.name}{OLD_TAG}").exists()
    ):
        return False
    try:
        manifest = read_manifest(out)
        if manifest is None or manifest.stage != "train" or keys.CHECKPOINT_FILE not in manifest.files:
            return False
        wanted = json.loads(strict_json(content_config(cfg)))  # as commit_output wrote it
        if manifest.config != wanted:
            return False
        recorded = [entry.get("fingerprint") for entry in manifest.extra.get("data") or []]
        return recorded == [fingerprint(d) for d in cfg.data] and (out / keys.METRICS_JSON).is_file()
    except (PantryError, OSError, ValueError, TypeError, AttributeError):
        return False


def resumable(cfg: TrainConfig) -> TrainConfig:
    """`cfg`, with resume=true when its out holds an interrupted run (a checkpoint in OUT's
    staging folder): what a job run again after its process or node died finds there, and
    continues, to the bytes an uninterrupted run writes. A writer still alive there is
    refused by `pantry.outputs` (OutputBusy), as before. A staging folder that holds a
    manifest is a whole run never swapped in, which the next writer clears: no resume."""
    staging = staging_path(Path(cfg.out))
    if cfg.resume or cfg.overwrite or (staging / keys.MANIFEST_FILE).is_file():
        return cfg
    if not (staging / keys.CHECKPOINT_FILE).is_file():
        return cfg
    return dataclasses.replace(cfg, resume=True)
