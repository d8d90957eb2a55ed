"""pantry generate n_objects=5 n_graphs=1000 seed=0 out=datasets/n5_s0

Samples scenes, solves them with the expert and writes the Parquet dataset.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from omegaconf import DictConfig

from pantry import keys
from pantry.cli.app import to_schema
from pantry.config import GenerateConfig
from pantry.dataset import read_info, write_dataset
from pantry.errors import PantryError

# Keys that change where or how a dataset is written, not what it contains.
NOT_CONTENT = ("out", "overwrite", "progress")


def content_config(cfg: GenerateConfig) -> dict:
    return {k: v for k, v in dataclasses.asdict(cfg).items() if k not in NOT_CONTENT}


def existing_dataset_matches(cfg: GenerateConfig) -> bool:
    """True when `cfg.out` already holds this exact dataset; raises if it holds something else."""
    out = Path(cfg.out)
    if not out.exists():
        return False
    if not out.is_dir():
        raise PantryError(f"out={cfg.out!r} exists and is not a folder")
    if not (out / keys.INFO_FILE).exists():
        if any(out.iterdir()):
            raise PantryError(
                f"out={cfg.out!r} is a non-empty folder that is not a pantry dataset; refusing to replace it"
            )
        return False
    try:
        info = read_info(out)
    except PantryError:
        if cfg.overwrite:
            return False
        raise
    old = {k: v for k, v in info.get("config", {}).items() if k not in NOT_CONTENT}
    if old == content_config(cfg):
        return True
    if not cfg.overwrite:
        raise PantryError(
            f"out={cfg.out!r} already holds a dataset made with another config; "
            "pass overwrite=true to replace it"
        )
    return False


def summary(out: str, info: dict) -> str:
    counts, frac = info["counts"], info["label_fraction"]
    labels = ", ".join(f"{name} {100 * frac[name]:.1f}%" for name in keys.LABEL_NAMES)
    return (
        f"{out}: {counts['graphs']} graphs of {info['config']['n_objects']} objects from "
        f"{counts['episodes']} episodes (mean length {info['episode_length']['mean']:.2f}, "
        f"max {info['episode_length']['max']}; {counts['scenes_dropped']} of "
        f"{counts['scenes_sampled']} scenes dropped); labels: {labels}"
    )


def run(cfg: DictConfig) -> None:
    config: GenerateConfig = to_schema(cfg)
    if existing_dataset_matches(config):
        print(f"up to date (same config and seed): {summary(config.out, read_info(config.out))}")
        return
    info = write_dataset(config.out, config, progress=config.progress)
    print(f"wrote {summary(config.out, info)}")
