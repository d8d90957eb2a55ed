"""Random valid configurations and scenes (DESIGN.md section 2, "Sampling")."""

from __future__ import annotations

import numpy as np

from pantry.config import WorldConfig
from pantry.errors import PantryError
from pantry.world.geometry import TOL, box_corners, footprint_gap, intersects, surrounded
from pantry.world.scene import Scene, Table


def table_from_config(cfg: WorldConfig) -> Table:
    return Table(cfg.width, cfg.depth, cfg.staging_depth, cfg.gripper_clearance)


def sample_configuration(rng: np.random.Generator, sizes: np.ndarray, cfg: WorldConfig) -> np.ndarray:
    """Poses (n, 3) for boxes of `sizes`, placed one by one in the work area.

    Each object tries, with probability `p_stack`, to go on a random placed object
    with nothing on it whose stack is below `max_levels`; otherwise on the table.
    A try is rejected when it leaves the work area, intersects a placed object,
    stands closer than `min_gap` to an object on the table, or leaves any object
    surrounded. After `max_attempts` rejected tries for one object the work area
    counts as too small and PantryError is raised, so sampling always terminates.
    """
    n = len(sizes)
    pos = np.zeros((n, 3))
    lo = np.zeros((n, 3))
    hi = np.zeros((n, 3))
    level = np.zeros(n, dtype=np.int64)  # 1 on the table, 2 on one object, ...
    covered = np.zeros(n, dtype=bool)  # something already rests on it
    for i in range(n):
        sx, sy, _ = sizes[i]
        for _ in range(cfg.max_attempts):
            carrier = -1
            if i > 0 and rng.random() < cfg.p_stack:
                open_tops = np.flatnonzero(~covered[:i] & (level[:i] < cfg.max_levels))
                if len(open_tops):
                    carrier = int(open_tops[rng.integers(len(open_tops))])
            if carrier >= 0:
                # The centre of the footprint must lie on the carrier's top face.
                x = rng.uniform(lo[carrier, 0], hi[carrier, 0])
                y = rng.uniform(lo[carrier, 1], hi[carrier, 1])
                z = hi[carrier, 2]
            else:
                x = rng.uniform(sx / 2, cfg.width - sx / 2)
                y = rng.uniform(sy / 2, cfg.depth - sy / 2)
                z = 0.0
            pose = np.array([x, y, z])
            new_lo, new_hi = box_corners(pose, sizes[i])
            if not _fits(new_lo, new_hi, lo[:i], hi[:i], pos[:i], z, cfg):
                continue
            lo[i], hi[i], pos[i] = new_lo, new_hi, pose
            if surrounded(lo[: i + 1], hi[: i + 1], cfg.gripper_clearance).any():
                continue
            level[i] = level[carrier] + 1 if carrier >= 0 else 1
            if carrier >= 0:
                covered[carrier] = True
            break
        else:
            raise PantryError(
                f"could not place object {i + 1} of {n} after {cfg.max_attempts} tries: the "
                f"{cfg.width} x {cfg.depth} m work area is too small for {n} objects of these sizes"
            )
    return pos


def _fits(
    new_lo: np.ndarray,
    new_hi: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    pos: np.ndarray,
    z: float,
    cfg: WorldConfig,
) -> bool:
    """Whether a new box stays in the work area, hits nothing, and keeps its table gap."""
    inside = (
        new_lo[0] >= -TOL
        and new_lo[1] >= -TOL
        and new_hi[0] <= cfg.width + TOL
        and new_hi[1] <= cfg.depth + TOL
    )
    if not inside or intersects(new_lo, new_hi, lo, hi).any():
        return False
    if z == 0.0 and len(lo):
        on_floor = np.abs(pos[:, 2]) <= TOL
        gaps = footprint_gap(new_lo, new_hi, lo[on_floor], hi[on_floor])
        if (gaps < cfg.min_gap - TOL).any():
            return False
    return True


def sample_scene(rng: np.random.Generator, n_objects: int, cfg: WorldConfig) -> Scene:
    """A scene of `n_objects` catalog objects with independent start and goal configurations."""
    names = list(cfg.objects)
    types = [names[k] for k in rng.integers(len(names), size=n_objects)]
    sizes = np.array([cfg.objects[t] for t in types], dtype=np.float64).reshape(n_objects, 3)
    start = sample_configuration(rng, sizes, cfg)
    goal = sample_configuration(rng, sizes, cfg)
    return Scene(types, sizes, start, goal, table_from_config(cfg))
