"""A plain scene sampler and generator of expert states (DESIGN.md sections 2-3).

The loop-per-object form of what `pantry generate` does: sample a start and a
goal configuration, let the reference expert solve the episode, keep the states
before each move. It follows the same rules as pantry but draws its own random
numbers (Python's `random`), so it reproduces pantry's rules, not its bytes.
Benchmarks time pantry's generator against it; tests check its invariants.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field

from tests.reference.expert import RefNoIntermediatePose, solve
from tests.reference.world import (
    TOL,
    RefState,
    RefTable,
    box,
    footprint_gap,
    intersect,
    surrounded_list,
)

YCB = {  # DESIGN.md section 2, the default catalog (x, y, z in metres)
    "003_cracker_box": (0.060, 0.158, 0.210),
    "004_sugar_box": (0.038, 0.089, 0.175),
    "005_tomato_soup_can": (0.066, 0.066, 0.101),
    "006_mustard_bottle": (0.058, 0.095, 0.190),
    "007_tuna_fish_can": (0.085, 0.085, 0.033),
    "008_pudding_box": (0.035, 0.110, 0.089),
    "009_gelatin_box": (0.028, 0.085, 0.114),
    "010_potted_meat_can": (0.050, 0.097, 0.082),
}


class RefTableTooSmall(RuntimeError):
    """An object found no place after `max_attempts` tries."""


@dataclass
class RefWorld:
    table: RefTable = RefTable()
    min_gap: float = 0.01
    p_stack: float = 0.35
    max_levels: int = 3
    max_attempts: int = 1000
    catalog: dict[str, tuple[float, float, float]] = field(default_factory=lambda: dict(YCB))


def sample_configuration(
    rng: random.Random, sizes: list, world: RefWorld
) -> list[tuple[float, float, float]]:
    """Poses for boxes of `sizes`, placed one by one in the work area (never in the strip)."""
    t = world.table
    placed: list[tuple[float, float, float]] = []
    level: list[int] = []  # 1 on the table, 2 on one object, ...
    covered: list[bool] = []  # something already rests on it
    for i, size in enumerate(sizes):
        sx, sy, _ = size
        for _ in range(world.max_attempts):
            carrier = None
            if placed and rng.random() < world.p_stack:
                tops = [j for j in range(len(placed)) if not covered[j] and level[j] < world.max_levels]
                if tops:
                    carrier = rng.choice(tops)
            if carrier is not None:
                (lo_c, hi_c) = box(placed[carrier], sizes[carrier])
                pose = (rng.uniform(lo_c[0], hi_c[0]), rng.uniform(lo_c[1], hi_c[1]), hi_c[2])
            else:
                pose = (rng.uniform(sx / 2, t.width - sx / 2), rng.uniform(sy / 2, t.depth - sy / 2), 0.0)
            if _fits(pose, i, placed, sizes, world, on_table=carrier is None):
                placed.append(pose)
                level.append(level[carrier] + 1 if carrier is not None else 1)
                covered.append(False)
                if carrier is not None:
                    covered[carrier] = True
                break
        else:
            raise RefTableTooSmall(
                f"object {i + 1} of {len(sizes)} found no place after {world.max_attempts} tries: "
                f"the work area is too small for these objects"
            )
    return placed


def _fits(pose, i: int, placed: list, sizes: list, world: RefWorld, on_table: bool) -> bool:
    """The new box is in the work area, hits nothing, keeps its gap, surrounds no one."""
    t = world.table
    new = box(pose, sizes[i])
    lo, hi = new
    if lo[0] < -TOL or lo[1] < -TOL or hi[0] > t.width + TOL or hi[1] > t.depth + TOL:
        return False
    others = [box(placed[j], sizes[j]) for j in range(len(placed))]
    if any(intersect(new, b) for b in others):
        return False
    if on_table:
        for j, b in enumerate(others):
            if abs(placed[j][2]) <= TOL and footprint_gap(new, b) < world.min_gap - TOL:
                return False
    return not any(surrounded_list([*others, new], t.gripper_clearance))


def sample_scene(rng: random.Random, n_objects: int, world: RefWorld) -> tuple[list[str], RefState]:
    """Object types drawn uniformly from the catalog, then a start and a goal configuration."""
    names = list(world.catalog)
    types = [rng.choice(names) for _ in range(n_objects)]
    sizes = [world.catalog[name] for name in types]
    start = sample_configuration(rng, sizes, world)
    goal = sample_configuration(rng, sizes, world)
    return types, RefState(list(sizes), start, goal, world.table)


@dataclass
class RefDataset:
    states: list[dict]  # one per graph: sizes, pos, goal, labels, move node / kind / dest, episode
    dropped: int  # scenes dropped for lack of an intermediate pose


def generate(
    n_objects: int,
    n_graphs: int,
    seed: int = 0,
    world: RefWorld | None = None,
    strategy: str = "staging",
    grid_step: float = 0.01,
    max_drop_fraction: float = 0.1,
) -> RefDataset:
    """`n_graphs` expert states of episodes with `n_objects` objects (the last episode may be cut)."""
    world = world or RefWorld()
    rng = random.Random(seed)
    states: list[dict] = []
    scenes = dropped = episode = 0
    while len(states) < n_graphs:
        _, scene = sample_scene(rng, n_objects, world)
        scenes += 1
        try:
            steps = solve(scene, strategy, grid_step)
        except RefNoIntermediatePose:
            dropped += 1
            if dropped > max_drop_fraction * scenes and scenes >= 10:
                raise RuntimeError(
                    f"dropped {dropped} of {scenes} scenes: the table is too crowded"
                ) from None
            continue
        for k, step in enumerate(steps[: n_graphs - len(states)]):
            states.append(
                {
                    "episode": episode,
                    "step": k,
                    "sizes": scene.sizes,
                    "pos": step.pos,
                    "goal": scene.goal,
                    "labels": step.labels,
                    "move": (step.move.node, step.move.kind, step.move.dest),
                }
            )
        episode += 1
    return RefDataset(states, dropped)
