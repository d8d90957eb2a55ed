"""Intermediate poses: where the expert parks an object that is in the way.

A pose qualifies when the move is legal, it is on the table, it leaves no object
surrounded that was not, and its footprint keeps `gripper_clearance` from the
goal footprint of every object that is not at its goal (the moved object
included). Candidates come from a grid scan and are checked all at once.
"""

from __future__ import annotations

import numpy as np

from pantry.world.geometry import (
    TOL,
    box_corners,
    footprint_gap,
    intersects,
    side_cover,
    surrounded,
)
from pantry.world.scene import Scene

SCAN_CHUNK = 128  # candidate poses checked per vectorised batch


class NoIntermediatePose(RuntimeError):
    """No pose on the table qualifies: the scene is too dense for this strategy."""


def _axis(low: float, high: float, step: float) -> np.ndarray:
    """Grid coordinates from low to high inclusive (empty when the box does not fit)."""
    if high < low - TOL:
        return np.empty(0)
    count = int(np.floor((high - low) / step + TOL)) + 1
    return low + step * np.arange(count)


def staging_grid(scene: Scene, i: int, step: float) -> np.ndarray:
    """Candidate (x, y) centres on the staging strip, scanned from the far edge, left to right."""
    sx, sy, _ = scene.sizes[i]
    t = scene.table
    xs = _axis(sx / 2, t.width - sx / 2, step)
    ys = _axis(t.depth + sy / 2, t.total_depth - sy / 2, step)[::-1]
    gy, gx = np.meshgrid(ys, xs, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=-1)


def table_grid(scene: Scene, i: int, step: float) -> np.ndarray:
    """Candidate (x, y) centres anywhere on the table, in scan order."""
    sx, sy, _ = scene.sizes[i]
    t = scene.table
    xs = _axis(sx / 2, t.width - sx / 2, step)
    ys = _axis(sy / 2, t.total_depth - sy / 2, step)
    gy, gx = np.meshgrid(ys, xs, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=-1)


def qualifying(scene: Scene, i: int, centres: np.ndarray) -> np.ndarray:
    """(C,) which table poses at `centres` (C, 2) are valid intermediate poses for object i."""
    n = scene.n
    clearance = scene.table.gripper_clearance
    poses = np.concatenate([centres, np.zeros((len(centres), 1))], axis=1)  # (C, 3)
    cand_lo, cand_hi = box_corners(poses, np.broadcast_to(scene.sizes[i], poses.shape))
    lo, hi = scene.corners()
    others = np.arange(n) != i

    ok = ~intersects(cand_lo[:, None], cand_hi[:, None], lo[None, others], hi[None, others]).any(1)

    # Keep clear of goal footprints of everything still to be placed after this move.
    # (the moved object is open afterwards: its own goal footprint is kept clear too).
    still_open = ~scene.at_goal()
    still_open[i] = True
    goal_lo, goal_hi = scene.goal_corners()
    gaps = footprint_gap(
        cand_lo[:, None], cand_hi[:, None], goal_lo[None, still_open], goal_hi[None, still_open]
    )
    ok &= np.all(gaps >= clearance - TOL, axis=1)

    # The moved object itself must not end up surrounded by the others.
    own_cover = side_cover(cand_lo, cand_hi, lo[others], hi[others], clearance)  # (C, n-1, 4)
    ok &= ~np.all(own_cover.any(axis=1), axis=-1)

    # Nobody else may become surrounded: their sides blocked by the rest, or by i's new box.
    before = surrounded(lo, hi, clearance)
    idx = np.flatnonzero(others)
    rest_cover = side_cover(lo[idx], hi[idx], lo[idx], hi[idx], clearance)  # (m, m, 4)
    rest_cover[np.arange(len(idx)), np.arange(len(idx))] = False
    base = rest_cover.any(axis=1)  # (m, 4)
    by_new = side_cover(lo[idx], hi[idx], cand_lo, cand_hi, clearance)  # (m, C, 4)
    after = np.all(base[:, None] | by_new, axis=-1)  # (m, C)
    ok &= ~np.any(after & ~before[idx, None], axis=0)
    return ok


def _first_qualifying(scene: Scene, i: int, centres: np.ndarray) -> np.ndarray | None:
    """The first of `centres` (in their order) that qualifies, checked a chunk at a time.

    Usually one of the first candidates qualifies, so scanning in chunks costs a
    fraction of checking the whole grid, with the same answer.
    """
    for start in range(0, len(centres), SCAN_CHUNK):
        chunk = centres[start : start + SCAN_CHUNK]
        ok = qualifying(scene, i, chunk)
        if ok.any():
            return np.array([*chunk[int(np.argmax(ok))], 0.0])
    return None


def intermediate_pose(scene: Scene, i: int, strategy: str, step: float) -> np.ndarray:
    """The pose the expert moves object i to; raises NoIntermediatePose if none qualifies."""
    pose = None
    if strategy == "nearest_free":
        centres = table_grid(scene, i, step)
        # nearest first; a stable sort keeps scan order among equally near poses
        order = np.argsort(np.linalg.norm(centres - scene.pos[i, :2], axis=1), kind="stable")
        pose = _first_qualifying(scene, i, centres[order])
    elif strategy != "staging":
        raise ValueError(f"unknown intermediate strategy {strategy!r}")
    if pose is None:
        pose = _first_qualifying(scene, i, staging_grid(scene, i, step))
    if pose is None:
        raise NoIntermediatePose(f"no intermediate pose on the table for object {i}")
    return pose
