"""Intermediate poses: where the expert parks an object that is in the way.

A pose qualifies when the move is legal, it is on the table, it leaves no object
surrounded that was not, and its footprint keeps `gripper_clearance` from the
goal footprint of every object that is not at its goal (the moved object
included). Candidates come from a grid scan and are checked all at once.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from pantry.world.geometry import (
    TOL,
    all_last,
    any_last,
    box_corners,
    footprint_gap,
    intersects,
    off_diagonal,
    self_cover,
    side_cover,
)
from pantry.world.scene import Scene, Table

SCAN_CHUNK = 128  # candidate poses checked per vectorised batch
FIRST_CHUNK = 8  # the batched staging scan starts small: one of the first few usually qualifies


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
    return _staging_centres(float(sx), float(sy), scene.table, step)


@functools.lru_cache(maxsize=256)
def _staging_centres(sx: float, sy: float, table: Table, step: float) -> np.ndarray:
    # The catalog holds a handful of sizes, so each grid is built once per size.
    xs = _axis(sx / 2, table.width - sx / 2, step)
    ys = _axis(table.depth + sy / 2, table.total_depth - sy / 2, step)[::-1]
    gy, gx = np.meshgrid(ys, xs, indexing="ij")
    grid = np.stack([gx.ravel(), gy.ravel()], axis=-1)
    grid.flags.writeable = False  # shared between calls
    return grid


def table_grid(scene: Scene, i: int, step: float) -> np.ndarray:
    """Candidate (x, y) centres anywhere on the table, in scan order."""
    sx, sy, _ = scene.sizes[i]
    t = scene.table
    xs = _axis(sx / 2, t.width - sx / 2, step)
    ys = _axis(sy / 2, t.total_depth - sy / 2, step)
    gy, gx = np.meshgrid(ys, xs, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=-1)


def qualifying(scene: Scene, i: int, centres: np.ndarray, terms: SceneTerms | None = None) -> np.ndarray:
    """(C,) which table poses at `centres` (C, 2) are valid intermediate poses for object i.

    `terms`, from `scene_terms` for this scene and object, spares a scan of several
    chunks working them out again for each.
    """
    lo, hi = scene.corners()
    goal_lo, goal_hi = scene.goal_corners()
    ok = qualifying_batch(
        lo[None],
        hi[None],
        goal_lo[None],
        goal_hi[None],
        ~scene.at_goal()[None],
        scene.sizes[None],
        np.array([i]),
        np.asarray(centres, dtype=np.float64)[None],
        scene.table.gripper_clearance,
        terms,
    )
    return ok[0]


_MIRRORED = [1, 0, 3, 2]  # SIDES (+x, -x, +y, -y) seen from the other box of a pair

SceneTerms = tuple[np.ndarray, np.ndarray]  # (surrounded before (B, n), sides others block (B, m, 4))


def scene_terms(lo: np.ndarray, hi: np.ndarray, node: np.ndarray, clearance: float) -> SceneTerms:
    """What `qualifying_batch` needs of scenes (B, n, 3) and moved objects `node` (B,) whatever
    the candidate poses: which objects are surrounded now, and which sides of each object
    the others, less the moved one, block (from one side cover of the scene for both)."""
    n = lo.shape[-2]
    cover = self_cover(lo, hi, clearance)  # (B, m, j, 4)
    cover &= off_diagonal(n)[None, :, :, None]
    before = all_last(any_last(cover, axis=2))  # (B, n): `surrounded`
    others = np.arange(n)[None] != node[:, None]  # (B, n)
    base = any_last(cover & others[:, None, :, None], axis=2)  # (B, m, 4)
    return before, base


def qualifying_batch(
    lo: np.ndarray,
    hi: np.ndarray,
    goal_lo: np.ndarray,
    goal_hi: np.ndarray,
    is_open: np.ndarray,
    sizes: np.ndarray,
    node: np.ndarray,
    centres: np.ndarray,
    clearance: float,
    terms: SceneTerms | None = None,
) -> np.ndarray:
    """(B, C): which poses at `centres` (B, C, 2) qualify for moving object `node[b]` of scene b.

    Scenes are given by their corners (B, n, 3), goal corners, `is_open` (B, n)
    and `sizes` (B, n, 3); `terms` is `scene_terms` of them when the caller has it.
    """
    n_scenes, n = lo.shape[:2]
    rows = np.arange(n_scenes)
    poses = np.concatenate([centres, np.zeros(centres.shape[:-1] + (1,))], axis=-1)  # (B, C, 3)
    cand_lo, cand_hi = box_corners(poses, sizes[rows, node][:, None, :])  # (B, C, 3)
    others = np.arange(n)[None] != node[:, None]  # (B, n)

    hits = intersects(cand_lo[:, :, None], cand_hi[:, :, None], lo[:, None], hi[:, None])  # (B, C, n)
    ok = ~np.any(hits & others[:, None], axis=-1)

    # Keep clear of goal footprints of everything still to be placed after this move.
    # (the moved object is open afterwards: its own goal footprint is kept clear too).
    still_open = is_open.copy()
    still_open[rows, node] = True
    gaps = footprint_gap(cand_lo[:, :, None], cand_hi[:, :, None], goal_lo[:, None], goal_hi[:, None])
    ok &= np.all((gaps >= clearance - TOL) | ~still_open[:, None], axis=-1)

    # The moved object itself must not end up surrounded by the others.
    cover = side_cover(cand_lo, cand_hi, lo, hi, clearance)  # (B, C, n, 4): j blocks a side of c
    own_cover = cover & others[:, None, :, None]
    ok &= ~all_last(any_last(own_cover, axis=2))

    # Nobody else may become surrounded: their sides blocked by the rest, or by i's new box.
    before, base = scene_terms(lo, hi, node, clearance) if terms is None else terms  # (B, n), (B, m, 4)
    # Side cover is symmetric: c blocks side +x of j exactly when j blocks side -x of c (the
    # same overlaps and the same gap), so the cover of the objects by the new box is `cover`
    # with its two box axes and each axis's two sides swapped (side_cover(lo, hi, cand_lo, ...)).
    by_new = cover.transpose(0, 2, 1, 3)[..., _MIRRORED]  # (B, m, C, 4)
    after = all_last(base[:, :, None] | by_new)  # (B, m, C)
    ok &= ~np.any(after & ~before[:, :, None] & others[:, :, None], axis=1)
    return ok


def _first_qualifying(
    scene: Scene, i: int, centres: np.ndarray, terms: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray | None:
    """The first of `centres` (in their order) that qualifies, checked a chunk at a time.

    Usually one of the first candidates qualifies, so scanning in chunks (small
    first, doubling up to SCAN_CHUNK, as `staging_poses` does) costs a fraction of
    checking the whole grid, with the same answer. What the chunks share (the scene's
    boxes, `scene_terms`) is worked out once, and each chunk is checked by
    `_qualifying_one`, `qualifying_batch`'s conditions for one scene in fewer array
    operations (a rollout scans for one scene at a time, where their count is the cost;
    tests hold the two to the same answers). `terms`: see `intermediate_pose`.
    """
    if not len(centres):
        return None
    lo, hi = scene.corners()
    goal_lo, goal_hi = scene.goal_corners()
    clearance = scene.table.gripper_clearance
    before, base = _scan_terms(lo, hi, i, clearance) if terms is None else terms
    still_open = ~scene.at_goal()
    still_open[i] = True  # the moved object is open afterwards: its own goal footprint is kept clear
    others = np.arange(scene.n) != i
    fixed = _ScanTerms(lo, hi, goal_lo[:, :2], goal_hi[:, :2], still_open, others, before, base)
    size = scene.sizes[i]
    start, width = 0, FIRST_CHUNK
    while start < len(centres):
        chunk = np.asarray(centres[start : start + width], dtype=np.float64)
        ok = _qualifying_one(_near(fixed, chunk, size[:2] * 0.5, clearance), size, chunk, clearance)
        if ok.any():
            return np.array([*chunk[int(np.argmax(ok))], 0.0])
        start += width
        width = min(2 * width, SCAN_CHUNK)
    return None


@dataclass
class _ScanTerms:
    """What `_qualifying_one` needs of a scene and moved object whatever the candidates."""

    lo: np.ndarray  # (n, 3) the boxes now
    hi: np.ndarray
    goal_lo: np.ndarray  # (n, 2) goal footprints
    goal_hi: np.ndarray
    still_open: np.ndarray  # (n,) not at its goal after the move (the moved object included)
    others: np.ndarray  # (n,) every object but the moved one
    before: np.ndarray  # (n,) surrounded now
    base: np.ndarray  # (n, 4) sides the others, less the moved object, block


REACH_MARGIN = 1e-3  # m: objects and goals this far beyond the clearance are surely out of reach


def _near(t: _ScanTerms, centres: np.ndarray, half: np.ndarray, clearance: float) -> _ScanTerms:
    """`t` less the objects and goal footprints that no candidate box at `centres` (C, 2) can meet.

    Every condition of `_qualifying_one` on an object or a goal footprint needs it within
    `clearance` of a candidate box in both x and y (to intersect, to block a side, to come
    closer than the clearance to a goal); one that lies farther than that (plus a margin
    far above rounding) from all the candidates' footprints along x or y passes every
    condition whatever the candidate, and it cannot become surrounded by the new box
    (its sides the others block less the moved object are a subset of those blocked now).
    So dropping them leaves the answers as they are, and a chunk in the staging strip is
    checked against the few objects near it instead of all of them.
    """
    reach = clearance + REACH_MARGIN
    low = centres.min(axis=0) - half - reach  # (2,) the chunk's footprints, widened by the reach
    high = centres.max(axis=0) + half + reach
    near = ((t.hi[:, :2] > low) & (t.lo[:, :2] < high)).all(axis=1)
    goals = ((t.goal_hi > low) & (t.goal_lo < high)).all(axis=1) & t.still_open
    if near.all() and goals.all():
        return t
    return _ScanTerms(
        t.lo[near], t.hi[near], t.goal_lo[goals], t.goal_hi[goals], t.still_open[goals],
        t.others[near], t.before[near], t.base[near],
    )  # fmt: skip


def _qualifying_one(t: _ScanTerms, size: np.ndarray, centres: np.ndarray, clearance: float) -> np.ndarray:
    """(C,): `qualifying_batch` for one scene: which `centres` (C, 2) qualify as poses of the
    moved object (of `size`), with the same comparisons on the same numbers."""
    half = size[:2] * 0.5  # as box_corners: the pose minus and plus half the footprint
    cand_lo = np.zeros((len(centres), 3))  # the bottom at z = 0
    cand_hi = np.full((len(centres), 3), size[2])  # the top at the box's height
    cand_lo[:, :2] = centres - half
    cand_hi[:, :2] = centres + half
    hits, cover = _facing(cand_lo, cand_hi, t.lo, t.hi, clearance)  # (C, n), (C, n, 4)
    ok = ~(hits & t.others).any(axis=-1)

    goal_over = np.minimum(cand_hi[:, None, :2], t.goal_hi) - np.maximum(cand_lo[:, None, :2], t.goal_lo)
    gaps = -np.minimum(goal_over[..., 0], goal_over[..., 1])  # footprint_gap: (C, n)
    ok &= ((gaps >= clearance - TOL) | ~t.still_open).all(axis=-1)

    ok &= ~all_last((cover & t.others[:, None]).any(axis=1))  # the moved box not surrounded
    by_new = cover[..., _MIRRORED]  # (C, n, 4): the candidate blocks these sides of object j
    after = all_last(t.base | by_new)  # (C, n)
    ok &= ~(after & ~t.before & t.others).any(axis=-1)
    return ok


def _facing(
    lo_s: np.ndarray, hi_s: np.ndarray, lo_n: np.ndarray, hi_n: np.ndarray, clearance: float
) -> tuple[np.ndarray, np.ndarray]:
    """(S, N) `intersects` and (S, N, 4) `side_cover` of subject boxes (S, 3) and neighbour
    boxes (N, 3), with the same comparisons on the same numbers in fewer array operations.

    The overlaps per axis decide both whether two boxes intersect and whether they face
    each other; the gaps past either face come from one subtraction each way
    (`fl(a - b) = -fl(b - a)`, so `lo_s - hi_n >= -TOL` is `hi_n - lo_s <= TOL`, exactly).
    """
    s_lo, s_hi = lo_s[:, None, :], hi_s[:, None, :]
    over = (np.minimum(s_hi, hi_n) - np.maximum(s_lo, lo_n)) > TOL  # (S, N, 3)
    hits = all_last(over)
    facing = over[..., 1::-1] & over[..., 2:3]  # (S, N, 2): along y for the x sides, along x for y
    plus = lo_n[:, :2] - s_hi[..., :2]  # gaps past the subject's + faces
    minus = hi_n[:, :2] - s_lo[..., :2]  # the gaps past its - faces, negated
    near_plus = (plus >= -TOL) & (plus < clearance) & facing
    near_minus = (minus <= TOL) & (minus > -clearance) & facing
    cover = np.stack([near_plus, near_minus], axis=-1).reshape(*plus.shape[:2], 4)  # SIDES order
    return hits, cover


def _scan_terms(lo: np.ndarray, hi: np.ndarray, i: int, clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """`scene_terms` of one scene (boxes (n, 3)) and moved object i: (before (n,), base (n, 4))."""
    _, cover = _facing(lo, hi, lo, hi, clearance)
    cover &= off_diagonal(len(lo))[:, :, None]
    before = all_last(cover.any(axis=1))
    keep = np.arange(len(lo)) != i
    base = (cover & keep[None, :, None]).any(axis=1)
    return before, base


def staging_poses(
    lo: np.ndarray,
    hi: np.ndarray,
    goal_lo: np.ndarray,
    goal_hi: np.ndarray,
    is_open: np.ndarray,
    sizes: np.ndarray,
    node: np.ndarray,
    table: Table,
    step: float,
    terms: SceneTerms | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(poses (B, 3), found (B,)): the `staging` pose for object `node[b]` of each scene b.

    The staging scans of all scenes advance together, a chunk at a time (small
    first, since the first candidates usually qualify), until every scene has its
    pose or has run out of grid (`found` False: no intermediate pose). `terms`:
    `scene_terms` of these scenes and nodes, when the caller has them.
    """
    rows = np.arange(len(node))
    grids = [_staging_centres(float(sx), float(sy), table, step) for sx, sy in sizes[rows, node, :2]]
    lengths = np.array([len(g) for g in grids])
    poses = np.zeros((len(node), 3))
    found = np.zeros(len(node), dtype=bool)
    todo = rows[lengths > 0]
    before, base = scene_terms(lo, hi, node, table.gripper_clearance) if terms is None else terms  # once
    start, width = 0, FIRST_CHUNK
    while len(todo):
        centres = np.zeros((len(todo), width, 2))
        valid = np.zeros((len(todo), width), dtype=bool)
        for k, b in enumerate(todo):
            chunk = grids[b][start : start + width]
            centres[k, : len(chunk)] = chunk
            valid[k, : len(chunk)] = True
        ok = valid & qualifying_batch(
            lo[todo],
            hi[todo],
            goal_lo[todo],
            goal_hi[todo],
            is_open[todo],
            sizes[todo],
            node[todo],
            centres,
            table.gripper_clearance,
            (before[todo], base[todo]),
        )
        hit = ok.any(axis=1)
        poses[todo[hit], :2] = centres[hit, np.argmax(ok[hit], axis=1)]
        found[todo[hit]] = True
        start += width
        todo = todo[~hit & (lengths[todo] > start)]
        width = min(2 * width, SCAN_CHUNK)
    return poses, found


def intermediate_pose(
    scene: Scene, i: int, strategy: str, step: float, terms: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """The pose the expert moves object i to; raises NoIntermediatePose if none qualifies.

    `terms`, when the caller has them: `scene_terms` of this scene and object i, (which
    objects are surrounded now (n,), which sides of each the others less i block (n, 4)),
    so that the scan need not work them out (a rollout's legality check has them).
    """
    pose = None
    if strategy == "nearest_free":
        centres = table_grid(scene, i, step)
        # nearest first; a stable sort keeps scan order among equally near poses
        order = np.argsort(np.linalg.norm(centres - scene.pos[i, :2], axis=1), kind="stable")
        pose = _first_qualifying(scene, i, centres[order], terms)
    elif strategy != "staging":
        raise ValueError(f"unknown intermediate strategy {strategy!r}")
    if pose is None:
        pose = _first_qualifying(scene, i, staging_grid(scene, i, step), terms)
    if pose is None:
        raise NoIntermediatePose(f"no intermediate pose on the table for object {i}")
    return pose
