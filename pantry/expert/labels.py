"""The expert's per-object labels (DESIGN.md section 3).

For a state, with `open` the objects not at their goal:

- `surrounds(k)`: objects of `open` other than k that would be surrounded if k
  stood at its goal and everything else stayed;
- `blocks(i)`: (a) the goal box of some other open object intersects i's box, or
  (b) i is open and in `surrounds(k)` of some open k, or (c) i rests on an object
  that must move;
- `must_move(j)`: j is open or `blocks(j)`.

An object is `target` when it is open, free, its goal move is legal, that move
surrounds no one, and (for a goal above the table) its future carrier is at its
own goal and stays; else `intermediate` when it is free and blocks; else `leave`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantry.keys import INTERMEDIATE, LEAVE, TARGET
from pantry.world.geometry import GOAL_TOL, all_last, any_last, off_diagonal, rests_on, self_cover, side_cover
from pantry.world.scene import Scene, Table
from pantry.world.transition import goal_moves_legal_arrays, pairwise_hits


@dataclass
class Analysis:
    """Everything the labeller derived for one state, for the expert and for tests."""

    labels: np.ndarray  # (n,) int8 label codes
    open: np.ndarray  # (n,) not at goal
    free: np.ndarray  # (n,) graspable now
    blocks: np.ndarray  # (n,)
    must_move: np.ndarray  # (n,)
    surrounds: np.ndarray  # (n, n): [k, m] says m would be surrounded with k at its goal


def analyse(scene: Scene) -> Analysis:
    """Label every object of `scene` and keep the intermediate facts."""
    lo, hi = scene.corners()
    goal_lo, goal_hi = scene.goal_corners()
    return analyse_arrays(scene.pos, scene.goal, lo, hi, goal_lo, goal_hi, scene.table)


def analyse_arrays(
    pos: np.ndarray,
    goal: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    goal_lo: np.ndarray,
    goal_hi: np.ndarray,
    table: Table,
) -> Analysis:
    """`analyse` for poses and corners (..., n, 3): one scene, or a batch of scenes at once.

    The generator labels a whole batch of episodes per call; every field of the
    result then carries the same leading scene axes.
    """
    n = pos.shape[-2]
    clearance = table.gripper_clearance
    is_open = ~all_last(np.abs(pos - goal) <= GOAL_TOL)  # (..., n)
    on = rests_on(lo, hi)  # (..., n, n): [j, i] says j rests on i
    # which objects block which sides of which now: shared by `free` and `surrounds`
    now = self_cover(lo, hi, clearance) & off_diagonal(n)[:, :, None]  # (..., m, j, 4)
    blockers = now.sum(axis=-2, dtype=np.int16)  # (..., m, 4) how many objects block each side now
    free = ~any_last(on, axis=-2) & ~all_last(blockers > 0)

    both_open = is_open[..., :, None] & is_open[..., None, :]
    surrounds = surrounds_matrix(lo, hi, goal_lo, goal_hi, clearance, now, blockers) & both_open

    # (a): [k, i] says open k's goal box intersects i's current box.
    goal_hits = pairwise_hits(goal_lo, goal_hi, lo, hi)
    blocks_a = any_last(goal_hits & is_open[..., :, None], axis=-2)
    blocks_b = is_open & any_last(surrounds, axis=-2)
    # (c) looks down the stack: must_move spreads from carriers to what rests on them, one
    # level per round, until nothing changes (stacks are acyclic, so this ends).
    has_carrier = any_last(on)
    carrier = on.argmax(axis=-1)
    must_move = is_open | blocks_a | blocks_b
    while True:
        spread = must_move | (has_carrier & np.take_along_axis(must_move, carrier, axis=-1))
        if np.array_equal(spread, must_move):
            break
        must_move = spread
    blocks = blocks_a | blocks_b | (has_carrier & np.take_along_axis(must_move, carrier, axis=-1))

    # target: open, free, its goal move legal now, that move surrounds no one, and (for a
    # goal above the table) the carrier there is at its own goal and stays.
    legal, _, goal_carrier = goal_moves_legal_arrays(lo, hi, goal, goal_lo, goal_hi, table, free, goal_hits)
    raised = goal_carrier >= 0
    below = np.maximum(goal_carrier, 0)
    settled = ~np.take_along_axis(is_open, below, axis=-1) & ~np.take_along_axis(must_move, below, axis=-1)
    carrier_settled = ~raised | settled
    target = is_open & legal & ~any_last(surrounds) & carrier_settled
    labels = np.full(is_open.shape, LEAVE, dtype=np.int8)
    labels[free & blocks] = INTERMEDIATE
    labels[target] = TARGET
    return Analysis(labels, is_open, free, blocks, must_move, surrounds)


def surrounds_matrix(
    lo: np.ndarray,
    hi: np.ndarray,
    goal_lo: np.ndarray,
    goal_hi: np.ndarray,
    clearance: float,
    now: np.ndarray | None = None,
    blockers: np.ndarray | None = None,
) -> np.ndarray:
    """(..., n, n): [k, m] says m would be surrounded if k stood at its goal and the rest stayed.

    Computed for every k at once: a side of m is blocked with k moved when some
    object other than k blocks it now, or k's goal box would. The diagonal is False.
    `now` is the side cover among the current boxes (diagonal False), and `blockers` its
    count per side (`now.sum(axis=-2)`), if known.
    """
    n = lo.shape[-2]
    others = off_diagonal(n)
    if now is None:
        now = self_cover(lo, hi, clearance) & others[:, :, None]  # (..., m, j, 4)
    if blockers is None:
        blockers = now.sum(axis=-2, dtype=np.int16)  # (..., m, 4) how many objects block each side now
    # a side of m stays blocked once k has left when more block it than k alone: count > now[m, k]
    still = blockers[..., None, :, :] > now.swapaxes(-3, -2)  # (..., k, m, 4)
    by_goal = side_cover(lo, hi, goal_lo, goal_hi, clearance).swapaxes(-3, -2)  # (..., k, m, 4)
    return all_last(still | by_goal) & others  # (..., k, m)


def label_state(scene: Scene) -> np.ndarray:
    """(n,) int8 label codes for every object of `scene`."""
    return analyse(scene).labels
