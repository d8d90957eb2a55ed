"""Axis-aligned box geometry, vectorised over objects (and over scenes) with numpy.

A pose is `(x, y, z)`: `x, y` the centre of the footprint, `z` the height of the
bottom face. Every predicate here takes boxes as `(lo, hi)` corner arrays so one
function serves real states, hypothetical states and candidate placements; any
leading axes (a batch of scenes, shape (B, n, 3)) broadcast through.
"""

from __future__ import annotations

import functools

import numpy as np

TOL = 1e-9  # touching faces are not intersecting; equal heights are equal within this
GOAL_TOL = 1e-6  # an object is at its goal when every coordinate is this close

# Sides of a footprint, in the order the cover arrays use.
SIDES = ("+x", "-x", "+y", "-y")


# Multiplying a size by these gives the offsets from a pose to its lower and upper corner.
_LO_OFFSET = np.array([0.5, 0.5, 0.0])
_HI_OFFSET = np.array([0.5, 0.5, 1.0])


@functools.cache
def off_diagonal(n: int) -> np.ndarray:
    """(n, n) True except on the diagonal: "another object". Read-only, built once per n
    (numpy builds an n x n identity in microseconds, called tens of thousands of times a rollout)."""
    mask = ~np.eye(n, dtype=bool)
    mask.flags.writeable = False
    return mask


SHORT_AXIS = 16  # reductions over axes up to this long run as explicit ands / ors


def all_last(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """`np.all(x, axis)` for a short axis (x, y, z, the four sides, a few objects), as
    explicit ands: numpy's reduction over an axis of 2-16 costs 4-10 times more."""
    if x.shape[axis] > SHORT_AXIS:
        return np.all(x, axis=axis)
    x = np.moveaxis(x, axis, 0)
    out = x[0].copy()
    for k in range(1, len(x)):
        out &= x[k]
    return out


def any_last(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """`np.any(x, axis)` for a short axis (see `all_last`)."""
    if x.shape[axis] > SHORT_AXIS:
        return np.any(x, axis=axis)
    x = np.moveaxis(x, axis, 0)
    out = x[0].copy()
    for k in range(1, len(x)):
        out |= x[k]
    return out


def box_corners(pose: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of boxes standing at `pose` (both (..., 3))."""
    # Halving is exact in floating point, so these equal `x - sx / 2` etc. bit for bit.
    return pose - size * _LO_OFFSET, pose + size * _HI_OFFSET


def overlap(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Length by which intervals overlap per axis (negative: the gap between them)."""
    return np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b)


def intersects(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Whether boxes a and b share volume (broadcasting over leading axes)."""
    return all_last(overlap(lo_a, hi_a, lo_b, hi_b) > TOL)


def pairwise_intersects(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(..., n, n) matrix of box intersections, False on the diagonal."""
    hit = intersects(lo[..., :, None, :], hi[..., :, None, :], lo[..., None, :, :], hi[..., None, :, :])
    return hit & off_diagonal(lo.shape[-2])


def side_cover(
    lo_s: np.ndarray, hi_s: np.ndarray, lo_n: np.ndarray, hi_n: np.ndarray, clearance: float
) -> np.ndarray:
    """Which sides of subject boxes each neighbour box blocks for a gripper.

    A neighbour blocks side +x of a subject when their height ranges overlap, their
    y extents overlap, and it stands beyond the subject's +x face by less than
    `clearance` (touching counts). Subjects (..., m, 3) and neighbours (..., k, 3)
    (leading scene axes broadcast) give a result of shape (..., m, k, 4) in the
    order of `SIDES`. Pairs whose boxes intersect (possible in hypothetical
    states) block neither side.
    """
    lo_s, hi_s = lo_s[..., :, None, :], hi_s[..., :, None, :]  # (..., m, 1, 3)
    lo_n, hi_n = lo_n[..., None, :, :], hi_n[..., None, :, :]  # (..., 1, k, 3)
    over = overlap(lo_s, hi_s, lo_n, hi_n) > TOL  # (..., m, k, 3)
    # per axis a of the sides (x, y): the other horizontal extent and the heights overlap
    facing = over[..., 1::-1] & over[..., 2:3]  # (..., m, k, 2): [along y, along x]
    # gaps beyond the subject's + faces and its - faces, per axis: (..., m, k, 2, 2)
    near = np.empty(facing.shape + (2,), dtype=bool)
    for side, gaps in enumerate((lo_n[..., :2] - hi_s[..., :2], lo_s[..., :2] - hi_n[..., :2])):
        near[..., side] = (gaps >= -TOL) & (gaps < clearance) & facing
    return near.reshape(*near.shape[:-2], 4)  # [+x, -x, +y, -y]: SIDES


def self_cover(lo: np.ndarray, hi: np.ndarray, clearance: float) -> np.ndarray:
    """`side_cover(lo, hi, lo, hi, clearance)` (..., n, n, 4), from half the gaps.

    Among one set of boxes side -x of m is blocked by k exactly when side +x of k is by m
    (the same overlaps, the same subtraction `lo_m - hi_k`), so the - sides are the +
    sides with the two box axes swapped: the same booleans for half the comparisons.
    """
    over = overlap(lo[..., :, None, :], hi[..., :, None, :], lo[..., None, :, :], hi[..., None, :, :]) > TOL
    facing = over[..., 1::-1] & over[..., 2:3]  # (..., m, k, 2): symmetric in m and k
    gaps = lo[..., None, :, :2] - hi[..., :, None, :2]  # (..., m, k, 2): k beyond m's + faces
    plus = (gaps >= -TOL) & (gaps < clearance) & facing
    near = np.empty(plus.shape[:-1] + (2, 2), dtype=bool)
    near[..., 0] = plus
    near[..., 1] = plus.swapaxes(-2, -3)
    return near.reshape(*near.shape[:-2], 4)  # [+x, -x, +y, -y]: SIDES


def surrounded(lo: np.ndarray, hi: np.ndarray, clearance: float) -> np.ndarray:
    """(..., n) whether every side of each box is blocked by some other box."""
    cover = self_cover(lo, hi, clearance)  # (..., n, n, 4)
    cover &= off_diagonal(lo.shape[-2])[:, :, None]
    return all_last(any_last(cover, axis=-2))


def rests_on(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(..., n, n) matrix: entry [j, i] says box j rests on box i.

    j rests on i when j's bottom face is at i's top face and the centre of j's
    footprint lies inside i's top face.
    """
    centre = (lo[..., :2] + hi[..., :2]) / 2  # (..., n, 2)
    level = np.abs(lo[..., :, None, 2] - hi[..., None, :, 2]) <= TOL  # (..., n, n)
    inside = all_last(
        (centre[..., :, None, :] >= lo[..., None, :, :2] - TOL)
        & (centre[..., :, None, :] <= hi[..., None, :, :2] + TOL)
    )
    return level & inside & off_diagonal(lo.shape[-2])


def supporters(pose: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(k,) which of the boxes (lo, hi) would carry a box whose bottom centre is `pose`."""
    level = np.abs(hi[:, 2] - pose[2]) <= TOL
    inside = np.all((pose[:2] >= lo[:, :2] - TOL) & (pose[:2] <= hi[:, :2] + TOL), axis=-1)
    return level & inside


def footprint_gap(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray) -> np.ndarray:
    """Gap between footprints: the larger of the x and y gaps (negative when they overlap)."""
    over = overlap(lo_a[..., :2], hi_a[..., :2], lo_b[..., :2], hi_b[..., :2])
    return -np.minimum(over[..., 0], over[..., 1])
