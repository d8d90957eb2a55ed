"""pantry generate n_objects=5 n_graphs=1000 seed=0 out=datasets/n5_s0

Samples scenes, solves them with the expert and writes the Parquet dataset.
"""

from __future__ import annotations

from omegaconf import DictConfig

from pantry import keys
from pantry.cli.app import to_schema
from pantry.config import GenerateConfig
from pantry.dataset import ensure_dataset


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
    info, created = ensure_dataset(config)
    status = "wrote" if created else "up to date (same config and seed):"
    print(f"{status} {summary(config.out, info)}")
