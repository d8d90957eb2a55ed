"""Training data drawn from many worlds, for a model that takes the world's constants as inputs.

A model handed the clearance, the gap and the work area as inputs (model=learned) can only
serve other worlds if its training scenes varied them: trained in one world, a doubled
clearance looks to it like a world shrunk by half, which it never saw (docs/models.md:
59 % accuracy). `varied_worlds` draws world variants around a base world, each from its own
numbers, and `varied_datasets` names one generator config per (object count, world), so that
`pantry train "data=[...]"` mixes them. The ranges leave out on purpose the values of
profile=beyond's unseen worlds (min_gap 0, stacks of 5, the cube catalog, scaled boxes, a
0.6 x 0.45 or 1.2 x 0.9 m table, clearance 0.06 m is drawn around, not at): those stay unseen.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from pantry.config import ExpertConfig, GenerateConfig, WorldConfig


@dataclass(frozen=True)
class WorldRanges:
    """Where the drawn worlds' constants lie (the base world's objects and staging strip stay)."""

    clearance: tuple[float, float] = (0.015, 0.1)  # metres, log-uniform: the lengths' unit
    min_gap: tuple[float, float] = (0.003, 0.03)  # metres, uniform
    table_scale: tuple[float, float] = (0.85, 1.35)  # width and depth each times this, uniform
    max_levels: tuple[int, ...] = (2, 3, 4)
    p_stack: tuple[float, float] = (0.2, 0.5)

    def __post_init__(self) -> None:
        low, high = self.clearance
        if not 0 < low <= high:
            raise ValueError(f"clearance range must be 0 < low <= high, got {self.clearance!r}")
        if not 0 <= self.min_gap[0] <= self.min_gap[1]:
            raise ValueError(f"min_gap range must be 0 <= low <= high, got {self.min_gap!r}")
        if not 0 < self.table_scale[0] <= self.table_scale[1]:
            raise ValueError(f"table_scale range must be 0 < low <= high, got {self.table_scale!r}")
        if not self.max_levels or min(self.max_levels) < 1:
            raise ValueError(f"max_levels must be a non-empty choice of levels >= 1, got {self.max_levels!r}")
        if not 0 <= self.p_stack[0] <= self.p_stack[1] <= 1:
            raise ValueError(f"p_stack range must lie in [0, 1], got {self.p_stack!r}")


def varied_worlds(
    base: WorldConfig, count: int, seed: int, ranges: WorldRanges | None = None
) -> list[WorldConfig]:
    """`count` worlds around `base`, world k drawn from `numpy.random.default_rng([seed, k])`
    alone (so the first k worlds do not depend on `count`)."""
    ranges = ranges or WorldRanges()
    found = []
    for k in range(count):
        rng = np.random.default_rng([seed, k])
        low, high = ranges.clearance
        clearance = math.exp(rng.uniform(math.log(low), math.log(high)))
        scale = rng.uniform(*ranges.table_scale)
        found.append(
            dataclasses.replace(
                base,
                gripper_clearance=round(clearance, 4),
                min_gap=round(rng.uniform(*ranges.min_gap), 4),
                width=round(base.width * scale, 3),
                depth=round(base.depth * scale, 3),
                max_levels=int(ranges.max_levels[rng.integers(len(ranges.max_levels))]),
                p_stack=round(rng.uniform(*ranges.p_stack), 3),
            )
        )
    return found


def varied_datasets(
    base: WorldConfig,
    expert: ExpertConfig,
    counts: list[int],
    graphs: int,
    worlds_per_count: int,
    seed: int,
    root: str,
    base_share: int = 0,
    ranges: WorldRanges | None = None,
) -> list[GenerateConfig]:
    """Generator configs of `graphs` states per object count, split evenly over
    `worlds_per_count` worlds: the first `base_share` of them `base` itself, the rest drawn by
    `varied_worlds` (each count its own draws). Dataset i of count n is `root/n{n}_w{i}`,
    seeded `seed + 1000 n + i`."""
    if not 0 <= base_share <= worlds_per_count:
        raise ValueError(f"base_share must be in [0, {worlds_per_count}], got {base_share!r}")
    configs = []
    for n in counts:
        drawn = varied_worlds(base, worlds_per_count - base_share, seed * 1000 + n, ranges)
        for i, world in enumerate([base] * base_share + drawn):
            share = graphs // worlds_per_count + (1 if i < graphs % worlds_per_count else 0)
            configs.append(
                GenerateConfig(
                    n_objects=n,
                    n_graphs=share,
                    seed=seed + 1000 * n + i,
                    out=f"{root}/n{n}_w{i}",
                    progress=False,
                    world=world,
                    expert=expert,
                )
            )
    return configs
