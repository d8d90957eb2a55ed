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
from pantry.world.geometry import intersects, rests_on, side_cover, surrounded
from pantry.world.scene import Scene
from pantry.world.transition import goal_moves_legal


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
    n = scene.n
    clearance = scene.table.gripper_clearance
    lo, hi = scene.corners()
    goal_lo, goal_hi = scene.goal_corners()
    is_open = ~scene.at_goal()
    on = rests_on(lo, hi)  # (n, n): [j, i] says j rests on i
    free = ~on.any(axis=0) & ~surrounded(lo, hi, clearance)

    surrounds = surrounds_matrix(lo, hi, goal_lo, goal_hi, clearance) & is_open[:, None] & is_open[None]

    # (a): [k, i] says open k's goal box intersects i's current box.
    goal_hits = intersects(goal_lo[:, None], goal_hi[:, None], lo[None], hi[None])
    np.fill_diagonal(goal_hits, False)
    blocks_a = (goal_hits & is_open[:, None]).any(axis=0)
    blocks_b = is_open & surrounds.any(axis=0)
    # (c) looks down the stack, so settle carriers before what rests on them.
    carrier = np.where(on.any(axis=1), on.argmax(axis=1), -1)
    blocks = np.zeros(n, dtype=bool)
    must_move = np.zeros(n, dtype=bool)
    for i in np.argsort(lo[:, 2], kind="stable"):
        below = carrier[i]
        blocks[i] = blocks_a[i] or blocks_b[i] or (below >= 0 and must_move[below])
        must_move[i] = is_open[i] or blocks[i]

    # target: open, free, its goal move legal now, that move surrounds no one, and (for a
    # goal above the table) the carrier there is at its own goal and stays.
    legal, _, goal_carrier = goal_moves_legal(scene)
    carrier_settled = np.ones(n, dtype=bool)
    raised = goal_carrier >= 0
    carrier_settled[raised] = ~is_open[goal_carrier[raised]] & ~must_move[goal_carrier[raised]]
    target = is_open & legal & ~surrounds.any(axis=1) & carrier_settled
    labels = np.full(n, LEAVE, dtype=np.int8)
    labels[free & blocks] = INTERMEDIATE
    labels[target] = TARGET
    return Analysis(labels, is_open, free, blocks, must_move, surrounds)


def surrounds_matrix(
    lo: np.ndarray, hi: np.ndarray, goal_lo: np.ndarray, goal_hi: np.ndarray, clearance: float
) -> np.ndarray:
    """(n, n): [k, m] says m would be surrounded if k stood at its goal and the rest stayed.

    Computed for every k at once: a side of m is blocked with k moved when some
    object other than k blocks it now, or k's goal box would. The diagonal is False.
    """
    n = len(lo)
    idx = np.arange(n)
    now = side_cover(lo, hi, lo, hi, clearance)  # (m, j, 4)
    now[idx, idx] = False
    blockers = now.sum(axis=1)  # (m, 4) how many objects block each side now
    without_k = blockers[None] - now.transpose(1, 0, 2)  # (k, m, 4) ... once k has left
    by_goal = side_cover(lo, hi, goal_lo, goal_hi, clearance).transpose(1, 0, 2)  # (k, m, 4)
    result = np.all((without_k > 0) | by_goal, axis=-1)  # (k, m)
    result[idx, idx] = False
    return result


def label_state(scene: Scene) -> np.ndarray:
    """(n,) int8 label codes for every object of `scene`."""
    return analyse(scene).labels
