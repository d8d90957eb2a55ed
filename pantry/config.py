"""Typed config schemas for every stage, registered with Hydra's ConfigStore.

The YAML files under `conf/` fill these in; Hydra checks types on every override
and `OmegaConf.to_object` runs the `__post_init__` checks, so a bad value fails
before any work starts, with a message that names it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


@dataclass
class WorldConfig:
    """The table, the object catalog and the scene sampler (DESIGN.md section 2)."""

    width: float = 0.8  # work area x extent, metres
    depth: float = 0.6  # work area y extent
    staging_depth: float = 0.3  # strip behind the work area for intermediate placements
    min_gap: float = 0.01  # sampled table poses keep this gap to their neighbours
    gripper_clearance: float = 0.03  # a side closer than this to a neighbour is blocked
    p_stack: float = 0.35  # chance that a sampled object tries to go on top of another
    max_levels: int = 3  # stacks never get taller than this many objects
    max_attempts: int = 1000  # placement tries per object before the table counts as full
    # object type -> (sx, sy, sz) in metres; filled from conf/world/objects/*.yaml
    objects: dict[str, list[float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("width", "depth", "staging_depth"):
            value = getattr(self, name)
            _require(value > 0, f"world.{name} must be > 0 metres, got {value!r}")
        _require(self.min_gap >= 0, f"world.min_gap must be >= 0, got {self.min_gap!r}")
        _require(
            self.gripper_clearance >= 0,
            f"world.gripper_clearance must be >= 0, got {self.gripper_clearance!r}",
        )
        _require(0 <= self.p_stack <= 1, f"world.p_stack must be in [0, 1], got {self.p_stack!r}")
        _require(self.max_levels >= 1, f"world.max_levels must be >= 1, got {self.max_levels!r}")
        _require(self.max_attempts >= 1, f"world.max_attempts must be >= 1, got {self.max_attempts!r}")
        for name, size in self.objects.items():
            _require(
                len(size) == 3 and all(s > 0 for s in size),
                f"object {name!r} must have three sizes > 0 metres (x, y, z), got {list(size)!r}",
            )
            _require(
                size[0] <= self.width and size[1] <= self.depth,
                f"object {name!r} with footprint {size[0]} x {size[1]} does not fit "
                f"the {self.width} x {self.depth} work area",
            )


@dataclass
class ExpertConfig:
    """How the expert chooses intermediate poses (DESIGN.md section 3)."""

    intermediate: str = "staging"  # 'staging' (the paper) or 'nearest_free' (its future work)
    grid_step: float = 0.01  # resolution of the scan for intermediate poses, metres

    def __post_init__(self) -> None:
        choices = ("staging", "nearest_free")
        _require(
            self.intermediate in choices,
            f"expert.intermediate must be one of {choices}, got {self.intermediate!r}",
        )
        _require(self.grid_step > 0, f"expert.grid_step must be > 0, got {self.grid_step!r}")


@dataclass
class GenerateConfig:
    """`pantry generate`: scenes and expert labels into a Parquet dataset."""

    n_objects: int = 5  # the paper's training scenes hold five objects
    n_graphs: int = 1000  # the paper: about 1000 states per dataset
    seed: int = 0
    out: str = "datasets/n5_s0"
    overwrite: bool = False  # replace an existing dataset made with another config
    progress: bool = True
    max_drop_fraction: float = 0.1  # more dropped scenes than this means the table is too crowded
    world: WorldConfig = field(default_factory=WorldConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)

    def __post_init__(self) -> None:
        _require(self.n_objects >= 1, f"n_objects must be >= 1, got {self.n_objects!r}")
        _require(self.n_objects <= 1000, f"n_objects must be <= 1000, got {self.n_objects!r}")
        _require(self.n_graphs >= 1, f"n_graphs must be >= 1, got {self.n_graphs!r}")
        _require(self.seed >= 0, f"seed must be >= 0, got {self.seed!r}")
        _require(bool(self.out), "out must name a folder, got an empty string")
        _require(
            len(self.world.objects) > 0, "world.objects is empty: pick a catalog, e.g. world/objects=ycb"
        )
        _require(
            0 <= self.max_drop_fraction <= 1,
            f"max_drop_fraction must be in [0, 1], got {self.max_drop_fraction!r}",
        )


STAGE_SCHEMAS: dict[str, Any] = {
    "generate": GenerateConfig,
}


def register_configs() -> None:
    """Register every stage schema under `<stage>_schema` for the root configs' defaults."""
    # `${parent:${out}}` puts a sweep's multirun.yaml beside the runs it launched.
    OmegaConf.register_new_resolver("parent", lambda path: os.path.dirname(str(path)) or ".", replace=True)
    store = ConfigStore.instance()
    for stage, schema in STAGE_SCHEMAS.items():
        store.store(name=f"{stage}_schema", node=schema)
