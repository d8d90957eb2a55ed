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
from pantry.world.geometry import TOL, intersects, rests_on, supporters, surrounded
from pantry.world.scene import Scene
from pantry.world.transition import move_violation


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

    surrounds = np.zeros((n, n), dtype=bool)
    for k in np.flatnonzero(is_open):
        lo_k, hi_k = lo.copy(), hi.copy()
        lo_k[k], hi_k[k] = goal_lo[k], goal_hi[k]
        surrounds[k] = surrounded(lo_k, hi_k, clearance) & is_open
        surrounds[k, k] = False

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

    labels = np.full(n, LEAVE, dtype=np.int8)
    for i in range(n):
        if is_open[i] and free[i] and _goal_move_ready(scene, i, lo, hi, is_open, must_move, surrounds):
            labels[i] = TARGET
        elif free[i] and blocks[i]:
            labels[i] = INTERMEDIATE
    return Analysis(labels, is_open, free, blocks, must_move, surrounds)


def _goal_move_ready(
    scene: Scene,
    i: int,
    lo: np.ndarray,
    hi: np.ndarray,
    is_open: np.ndarray,
    must_move: np.ndarray,
    surrounds: np.ndarray,
) -> bool:
    """Whether open, free object i can go to its goal now and stay there for good."""
    if surrounds[i].any() or move_violation(scene, i, scene.goal[i]) is not None:
        return False
    if scene.goal[i, 2] > TOL:
        carriers = supporters(scene.goal[i], lo, hi)
        carriers[i] = False
        j = int(np.flatnonzero(carriers)[0])  # the legal move guarantees exactly one
        if is_open[j] or must_move[j]:
            return False
    return True


def label_state(scene: Scene) -> np.ndarray:
    """(n,) int8 label codes for every object of `scene`."""
    return analyse(scene).labels
