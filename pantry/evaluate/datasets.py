"""Which datasets an evaluation scores, and whether an earlier evaluation still stands, without torch.

`pantry reproduce` asks both of every run before it evaluates anything; importing
torch costs seconds on a loaded machine, so these read manifests, dataset info and
fingerprints only. Scoring itself is in pantry.evaluate.zero_shot.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from omegaconf import OmegaConf

from pantry import keys
from pantry.config import EvaluateConfig, GenerateConfig
from pantry.dataset import dataset_is_current, ensure_dataset, fingerprint, is_dataset, read_info
from pantry.errors import PantryError
from pantry.outputs import locate, read_output
from pantry.paths import run_datasets
from pantry.provenance import read_provenance
from pantry.train.state import checkpoint_sha256


def generator_config(
    base: dict, n_objects: int, n_graphs: int, seed: int, out: str, progress: str | bool
) -> GenerateConfig:
    """The training data's generator config with another object count, size and seed."""
    kept = {k: v for k, v in base.items() if k in ("world", "expert", "max_drop_fraction")}
    key = json.dumps(kept, sort_keys=True, default=str)
    if key not in _GENERATOR_CONFIGS:  # OmegaConf's merge costs ~0.1 s: once per generator, not per dataset
        merged = OmegaConf.merge(OmegaConf.structured(GenerateConfig), kept)
        _GENERATOR_CONFIGS[key] = OmegaConf.to_object(merged)
    # the caller's own copy (it may replace fields); replace runs __post_init__'s checks again
    given = {"n_objects": int(n_objects), "n_graphs": int(n_graphs), "seed": int(seed), "out": str(out)}
    return dataclasses.replace(copy.deepcopy(_GENERATOR_CONFIGS[key]), progress=progress, **given)


_GENERATOR_CONFIGS: dict[str, GenerateConfig] = {}


def expand_datasets(entries: list[str]) -> list[str]:
    """Dataset folders from `entries`: each a dataset, or a folder of datasets (taken in name order)."""
    paths: list[str] = []
    for entry in entries:
        path = Path(entry)
        if is_dataset(path) or not path.is_dir():
            paths.append(entry)  # a dataset, or a bad path that the reader names
            continue
        inner = sorted(str(p) for p in path.iterdir() if is_dataset(p))
        if not inner:
            raise PantryError(f"data entry {entry!r} is neither a dataset nor a folder of datasets")
        paths.extend(inner)
    return paths


def evaluation_datasets(
    cfg: EvaluateConfig, training_data: list[str], generate: bool = True, recorded: list[dict] | None = None
) -> list:
    """Dataset folders to score: `cfg.data` as given, or one fresh dataset per object count.

    Fresh datasets use the generator of the run's training data (same table, catalog
    and expert) and are cached under `data_root`, named by object count, seed and a
    hash of that generator config, so runs that share a generator share the files.
    With `generate=False` nothing is written and a missing dataset's path is None.
    `recorded` is what the run recorded about its data when it trained (path, seed,
    fingerprint): the leakage guard trusts that, not the datasets as they are now.
    """
    if cfg.data:
        return expand_datasets(cfg.data)
    first = training_data[0]
    try:
        base = read_info(first)["config"]
    except PantryError as err:
        raise PantryError(
            f"cannot read the run's training dataset to copy its generator ({err}); pass data=[...]"
        ) from None
    if recorded:
        for entry in recorded:
            if Path(entry["path"]).exists() and fingerprint(entry["path"]) != entry["fingerprint"]:
                raise PantryError(
                    f"the run's training dataset {entry['path']!r} holds other data than the run trained "
                    "on (its fingerprint changed since); retrain the run, or pass data=[...]"
                )
        train_seeds = {entry["seed"] for entry in recorded}
    else:
        train_seeds = {read_info(d)["seed"] for d in training_data if Path(d).exists()}
    if cfg.seed in train_seeds:
        raise PantryError(f"evaluation seed={cfg.seed} is also a training dataset seed; pick another seed")
    world = json.dumps({k: base.get(k) for k in ("world", "expert")}, sort_keys=True)
    tag = hashlib.sha256(world.encode()).hexdigest()[:8]
    paths = []
    for n in cfg.n_objects:
        out = f"{cfg.data_root}/n{n}_g{cfg.n_graphs}_s{cfg.seed}_{tag}"
        generator = generator_config(base, n, cfg.n_graphs, cfg.seed, out, cfg.progress)
        if generate:
            ensure_dataset(generator)
        elif not dataset_is_current(generator):
            paths.append(None)
            continue
        paths.append(out)
    return paths


def _previous(out: Path, checkpoint_sha: str, dataset_shas: list[str]) -> list[dict] | None:
    """The rows of an earlier evaluation of the same checkpoint on the same data, if any."""
    out = locate(out)
    inputs = read_provenance(out).get("inputs", {})
    try:
        if (
            (out / keys.METRICS_JSON).is_file()
            and inputs.get("checkpoint_sha256") == checkpoint_sha
            and inputs.get("dataset_sha256") == dataset_shas
        ):
            return pq.read_table(out / keys.EVALUATION_FILE).to_pylist()
    except (OSError, ValueError, pa.ArrowException):
        pass
    return None


def previous_evaluation(cfg: EvaluateConfig) -> list[dict] | None:
    """The rows `evaluate_run(cfg)` would reuse, or None when it would score (without scoring)."""
    try:
        # the run's manifest holds its config as the checkpoint does: no torch.load needed
        run, manifest = read_output(cfg.run, "train", what="run")
        training = run_datasets(run, manifest.config["data"], manifest.extra.get("data"))
        paths = evaluation_datasets(cfg, training, generate=False)
        if None in paths:
            return None
        return _previous(Path(cfg.out), checkpoint_sha256(run), [fingerprint(p) for p in paths])
    except (PantryError, OSError, KeyError, TypeError):
        return None  # evaluate_run reports it
