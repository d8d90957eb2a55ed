"""Legality of configurations and moves, and the state transition function."""

from __future__ import annotations

import numpy as np

from pantry.world.geometry import (
    TOL,
    all_last,
    any_last,
    box_corners,
    intersects,
    off_diagonal,
    pairwise_intersects,
    rests_on,
    supporters,
    surrounded,
)
from pantry.world.scene import Scene, Table


class IllegalMoveError(ValueError):
    """A move that the world refuses; the message names the violated condition."""


def on_table(lo: np.ndarray, hi: np.ndarray, table: Table) -> np.ndarray:
    """(n,) whether footprints lie inside the table (work area plus staging strip)."""
    return (
        (lo[:, 0] >= -TOL)
        & (lo[:, 1] >= -TOL)
        & (hi[:, 0] <= table.width + TOL)
        & (hi[:, 1] <= table.total_depth + TOL)
    )


def configuration_violation(sizes: np.ndarray, pos: np.ndarray, table: Table) -> str | None:
    """Why `pos` is not a valid configuration (DESIGN.md section 2), or None if it is."""
    lo, hi = box_corners(pos, sizes)
    outside = np.flatnonzero(~on_table(lo, hi, table))
    if len(outside):
        return f"object {outside[0]} is not inside the table"
    hits = np.argwhere(np.triu(pairwise_intersects(lo, hi)))
    if len(hits):
        return f"objects {hits[0][0]} and {hits[0][1]} intersect"
    for i in range(len(pos)):
        if abs(pos[i, 2]) <= TOL:
            continue
        carriers = supporters(pos[i], lo, hi)
        carriers[i] = False
        if carriers.sum() != 1:
            return f"object {i} at z={pos[i, 2]:.4f} does not rest on exactly one object"
    return None


def move_violation(scene: Scene, i: int, pose: np.ndarray) -> str | None:
    """Why `move(i, pose)` is illegal in `scene`, or None if it is legal."""
    if not 0 <= i < scene.n:
        return f"object {i} does not exist (the scene has {scene.n} objects)"
    on = scene.rests_on()
    if on[:, i].any():
        return f"object {i} is not free: object {int(np.flatnonzero(on[:, i])[0])} rests on it"
    if scene.surrounded()[i]:
        return f"object {i} is not free: it is surrounded"
    pose = np.asarray(pose, dtype=np.float64)
    new_lo, new_hi = box_corners(pose[None], scene.sizes[i][None])
    if not on_table(new_lo, new_hi, scene.table)[0]:
        return f"object {i} at {np.round(pose, 4).tolist()} would not be inside the table"
    lo, hi = scene.corners()
    others = np.arange(scene.n) != i
    hits = others & intersects(new_lo, new_hi, lo, hi)
    if hits.any():
        return f"object {i} would intersect object {int(np.flatnonzero(hits)[0])}"
    if abs(pose[2]) > TOL:
        carriers = supporters(pose, lo, hi) & others
        if carriers.sum() != 1:
            return f"object {i} at z={pose[2]:.4f} would not rest on exactly one object"
    return None


def goal_moves_legal(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(legal, free, carrier): for every object at once, whether `move(i, goal_i)` is legal now.

    The batch form of `move_violation(scene, i, scene.goal[i])` (tests check they
    agree) for planners' hot paths: `free[i]` is `Scene.free`, and `carrier[i]` the
    object that would carry i at its goal (-1 for a goal on the table).
    """
    lo, hi = scene.corners()
    goal_lo, goal_hi = scene.goal_corners()
    return goal_moves_legal_arrays(lo, hi, scene.goal, goal_lo, goal_hi, scene.table)


def goal_moves_legal_arrays(
    lo: np.ndarray,
    hi: np.ndarray,
    goal: np.ndarray,
    goal_lo: np.ndarray,
    goal_hi: np.ndarray,
    table: Table,
    free: np.ndarray | None = None,
    goal_hits: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`goal_moves_legal` from poses and corners (..., n, 3), over any leading scene axes.

    A caller that has `free` (..., n) and `goal_hits` (..., i, j: i's goal box
    intersects j's box now, False on the diagonal) at hand passes them in.
    """
    others = off_diagonal(lo.shape[-2])
    if free is None:
        free = ~rests_on(lo, hi).any(axis=-2) & ~surrounded(lo, hi, table.gripper_clearance)
    hits = pairwise_hits(goal_lo, goal_hi, lo, hi) if goal_hits is None else goal_hits
    goal_z = goal[..., 2]
    level = np.abs(hi[..., None, :, 2] - goal_z[..., :, None]) <= TOL  # (..., i, j): j's top at i's goal
    centre = goal[..., :, None, :2]
    inside = all_last((centre >= lo[..., None, :, :2] - TOL) & (centre <= hi[..., None, :, :2] + TOL))
    carriers = level & inside & others  # (..., i, j)
    count = carriers.sum(axis=-1)
    raised = np.abs(goal_z) > TOL
    fits = _inside_table(goal_lo, goal_hi, table)
    legal = free & fits & ~any_last(hits) & (~raised | (count == 1))
    carrier = np.where(raised & (count == 1), carriers.argmax(axis=-1), -1)
    return legal, free, carrier


def pairwise_hits(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """(..., i, j): box i of a intersects box j of b, for i != j."""
    hit = intersects(
        lo_a[..., :, None, :], hi_a[..., :, None, :], lo_b[..., None, :, :], hi_b[..., None, :, :]
    )
    return hit & off_diagonal(lo_a.shape[-2])


def _inside_table(lo: np.ndarray, hi: np.ndarray, table: Table) -> np.ndarray:
    return (
        (lo[..., 0] >= -TOL)
        & (lo[..., 1] >= -TOL)
        & (hi[..., 0] <= table.width + TOL)
        & (hi[..., 1] <= table.total_depth + TOL)
    )


def apply_move(scene: Scene, i: int, pose: np.ndarray, check: bool = True) -> Scene:
    """The state after `move(i, pose)`; raises IllegalMoveError for an illegal move.

    `check=False` skips the legality check, for a caller whose move was checked already.
    """
    reason = move_violation(scene, i, pose) if check else None
    if reason is not None:
        raise IllegalMoveError(f"illegal move of object {i}: {reason}")
    after = scene.copy()
    after.pos[i] = pose
    return after
