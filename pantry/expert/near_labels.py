"""The expert's labels from the pairs of objects near each other, not from all n x n pairs.

`labels.analyse_arrays` builds (B, n, n, 4) arrays: at 100 objects most of its work is on
pairs too far apart to touch, hem in or carry each other. Every relation its rules use
(side cover, resting on, a goal box hitting a box, a goal resting on a box) holds only
between boxes whose footprints come within the gripper clearance, so here those
relations are computed on the pairs `near_pairs` lists and reduced per object; the one
term that reaches beyond neighbours, `surrounds` (an object already surrounded stays
surrounded whoever else moves), is counted for the far pairs in closed form. The result
is the same labels, bit for bit (tests compare the two on generated and random states),
at a cost that grows with the pairs near each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantry.keys import INTERMEDIATE, LEAVE, TARGET
from pantry.world.geometry import GOAL_TOL, TOL, all_last, intersects
from pantry.world.neighbours import all_pairs, near_pairs
from pantry.world.scene import Table


@dataclass
class NearAnalysis:
    """What the expert needs of a batch of states (B, n): labels, and the terms its staging scan
    reuses (`intermediate.scene_terms`)."""

    labels: np.ndarray  # (B, n) int8
    open: np.ndarray  # (B, n) not at goal
    free: np.ndarray  # (B, n)
    blocks: np.ndarray  # (B, n)
    must_move: np.ndarray  # (B, n)
    surrounded: np.ndarray  # (B, n) every side blocked now
    blockers: np.ndarray  # (B, n, 4) how many others block each side now
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray]  # (scene, i, j) near each other
    cover: np.ndarray  # (P, 4) the sides of i that j blocks now, per pair

    def scene_terms(self, rows: np.ndarray, node: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`intermediate.scene_terms` of scenes `rows` (R,) for moving object `node[r]` of each:
        (surrounded now (R, n), the sides the others less the moved one block (R, n, 4))."""
        s, i, j = self.pairs
        where = np.full(len(self.labels), -1)
        where[rows] = np.arange(len(rows))
        moved = np.full(len(self.labels), -1)
        moved[rows] = node
        mine = (where[s] >= 0) & (j == moved[s])
        by_moved = np.zeros((len(rows), *self.blockers.shape[1:]))
        by_moved[where[s[mine]], i[mine]] = self.cover[mine]
        return self.surrounded[rows], (self.blockers[rows] - by_moved) > 0


def _side_cover(lo_s, hi_s, lo_n, hi_n, clearance: float) -> np.ndarray:
    """`geometry.side_cover` of subject boxes (P, 3) by neighbour boxes (P, 3), pair by pair: (P, 4)."""
    over = (np.minimum(hi_s, hi_n) - np.maximum(lo_s, lo_n)) > TOL  # (P, 3)
    facing = over[:, 1::-1] & over[:, 2:3]  # (P, 2): along y for the x sides, along x for the y sides
    gaps = np.stack([lo_n[:, :2] - hi_s[:, :2], lo_s[:, :2] - hi_n[:, :2]], axis=-1)  # (P, 2, 2)
    near = (gaps >= -TOL) & (gaps < clearance) & facing[..., None]
    return near.reshape(len(near), 4)  # [+x, -x, +y, -y]


def _any_by(index: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    out = np.zeros(size, dtype=bool)
    out[index[mask]] = True
    return out


def _first_by(index: np.ndarray, values: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    """Per group of `index` (sorted), the first of `values` where `mask` holds, else -1."""
    out = np.full(size, -1, dtype=np.int64)
    chosen, taken = index[mask], values[mask]
    if len(chosen):
        first = np.ones(len(chosen), dtype=bool)
        first[1:] = chosen[1:] != chosen[:-1]
        out[chosen[first]] = taken[first]
    return out


def analyse_near(
    pos: np.ndarray,
    goal: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    goal_lo: np.ndarray,
    goal_hi: np.ndarray,
    table: Table,
    every_pair: bool = False,
) -> NearAnalysis:
    """`labels.analyse_arrays` for a batch (B, n, 3), from the near pairs only (same labels).

    `every_pair`: list all pairs instead of searching (a few objects: nearly all are near)."""
    n_scenes, n = pos.shape[:2]
    size = n_scenes * n
    clearance = table.gripper_clearance
    is_open = ~all_last(np.abs(pos - goal) <= GOAL_TOL)  # (B, n)
    # every relation below is between footprints closer than the clearance (now or at the goal)
    boxes_lo, boxes_hi = np.stack([lo, goal_lo], axis=2), np.stack([hi, goal_hi], axis=2)
    s, i, j = all_pairs(n_scenes, n) if every_pair else near_pairs(boxes_lo, boxes_hi, clearance)
    fi, fj = s * n + i, s * n + j  # flat object index of each end of a pair
    lo_f, hi_f = lo.reshape(size, 3), hi.reshape(size, 3)
    glo_f, ghi_f = goal_lo.reshape(size, 3), goal_hi.reshape(size, 3)
    open_f = is_open.reshape(size)

    lo_i, hi_i, lo_j, hi_j = lo_f[fi], hi_f[fi], lo_f[fj], hi_f[fj]  # (P, 3) each
    glo_i, ghi_i, open_i, open_j = glo_f[fi], ghi_f[fi], open_f[fi], open_f[fj]

    # now: which sides of i j blocks, and of j i blocks (what i's leaving takes away from j)
    cover = _side_cover(lo_i, hi_i, lo_j, hi_j, clearance)  # (P, 4)
    cover_of_j = _side_cover(lo_j, hi_j, lo_i, hi_i, clearance)
    blockers = np.stack([np.bincount(fi, weights=cover[:, k], minlength=size) for k in range(4)], axis=1)
    surrounded = all_last(blockers > 0)  # (B n,)

    # i rests on j: i's bottom at j's top, the centre of i's footprint on j's top face
    centre = (lo_i[:, :2] + hi_i[:, :2]) / 2
    rests = (np.abs(lo_i[:, 2] - hi_j[:, 2]) <= TOL) & all_last(
        (centre >= lo_j[:, :2] - TOL) & (centre <= hi_j[:, :2] + TOL)
    )
    carries = _any_by(fj, rests, size)  # something rests on j
    carrier = _first_by(fi, j, rests, size)  # the lowest-index object i rests on (argmax)
    has_carrier = carrier >= 0
    free = ~carries & ~surrounded

    # surrounds[k, m]: m surrounded with k at its goal; near pairs (k = i, m = j) exactly ...
    by_goal = _side_cover(lo_j, hi_j, glo_i, ghi_i, clearance)  # j's sides by i's goal
    both_open = open_i & open_j
    near_surrounds = all_last((blockers[fj] > cover_of_j) | by_goal) & both_open
    # ... and far pairs: neither box of k near m, so m is surrounded with k moved iff it is now
    trapped = open_f & surrounded  # (B n,) open and surrounded now
    per_scene = lambda v: np.repeat(v.reshape(n_scenes, n).sum(axis=1), n)  # noqa: E731
    near_trapped = np.bincount(fi, weights=trapped[fj], minlength=size)
    near_open = np.bincount(fj, weights=open_i, minlength=size)
    far_row = open_f & (per_scene(trapped) - trapped - near_trapped > 0)  # some far m, k = this
    far_col = trapped & (per_scene(open_f) - open_f - near_open > 0)  # some far open k, m = this
    surrounds_someone = _any_by(fi, near_surrounds, size) | far_row
    surrounded_by_some = _any_by(fj, near_surrounds, size) | far_col

    # (a): an open object's goal box intersects i's box now
    goal_hits = intersects(glo_i, ghi_i, lo_j, hi_j)  # i's goal box hits j now
    blocks_a = _any_by(fj, goal_hits & open_i, size)
    blocks_b = open_f & surrounded_by_some
    shape = (n_scenes, n)
    has_carrier, carrier = has_carrier.reshape(shape), np.maximum(carrier, 0).reshape(shape)
    must_move = is_open | blocks_a.reshape(shape) | blocks_b.reshape(shape)
    while True:  # (c): down the stacks, one level a round (as analyse_arrays)
        spread = must_move | (has_carrier & np.take_along_axis(must_move, carrier, axis=-1))
        if np.array_equal(spread, must_move):
            break
        must_move = spread
    blocks = (
        blocks_a.reshape(shape)
        | blocks_b.reshape(shape)
        | (has_carrier & np.take_along_axis(must_move, carrier, axis=-1))
    )

    # the goal move (transition.goal_moves_legal_arrays): j carries i at its goal when j's top
    # is at i's goal height and the centre of i's goal footprint lies on j's top face
    goal_i = goal.reshape(size, 3)[fi]
    on_goal = (np.abs(hi_j[:, 2] - goal_i[:, 2]) <= TOL) & all_last(
        (goal_i[:, :2] >= lo_j[:, :2] - TOL) & (goal_i[:, :2] <= hi_j[:, :2] + TOL)
    )
    count = np.bincount(fi, weights=on_goal, minlength=size).reshape(shape)
    goal_carrier = _first_by(fi, j, on_goal, size).reshape(shape)
    hits_any = _any_by(fi, goal_hits, size).reshape(shape)
    raised = np.abs(goal[..., 2]) > TOL
    fits = (
        (goal_lo[..., 0] >= -TOL)
        & (goal_lo[..., 1] >= -TOL)
        & (goal_hi[..., 0] <= table.width + TOL)
        & (goal_hi[..., 1] <= table.total_depth + TOL)
    )
    free = free.reshape(shape)
    legal = free & fits & ~hits_any & (~raised | (count == 1))
    goal_carrier = np.where(raised & (count == 1), goal_carrier, -1)
    below = np.maximum(goal_carrier, 0)
    settled = ~np.take_along_axis(is_open, below, axis=-1) & ~np.take_along_axis(must_move, below, axis=-1)
    target = is_open & legal & ~surrounds_someone.reshape(shape) & (~(goal_carrier >= 0) | settled)
    labels = np.full(shape, LEAVE, dtype=np.int8)
    labels[free & blocks] = INTERMEDIATE
    labels[target] = TARGET
    return NearAnalysis(
        labels,
        is_open,
        free,
        blocks,
        must_move,
        surrounded.reshape(shape),
        blockers.reshape(n_scenes, n, 4),
        (s, i, j),
        cover,
    )
