"""Which moves the world allows in a state, for every object at once, fast.

`move_violation` checks one move and says why it fails; the policies need the
answer for one object or for all of them in every step of their hot path.
`LegalMoves` evaluates the same conditions (DESIGN.md section 2, "A move", as
`pantry.world.transition` and `pantry.world.geometry` implement them, with the same
tolerances and the same floating-point expressions) for a set of subject objects
at once, one (subjects, n) array per coordinate, and keeps what is fixed for an
episode (sizes, goal boxes). "Surrounded" is not re-derived here: it calls the
world's `geometry.side_cover`, so the world and the rollout cannot disagree on it.
Tests check the rest against `move_violation`, `Scene.free` and the independent
reference (tests/reference) on random play and on touching boxes.
"""

from __future__ import annotations

import numpy as np

from pantry.world import Scene, geometry
from pantry.world.geometry import GOAL_TOL, TOL


class LegalMoves:
    """The legal target moves and graspable objects of states of one scene (fixed sizes and goals)."""

    def __init__(self, scene: Scene) -> None:
        n = scene.n
        self.goal = scene.goal.copy()
        self.clearance = scene.table.gripper_clearance
        half = scene.sizes[:, :2] / 2
        # lo = pos - below, hi = pos + above: the very expressions of geometry.box_corners.
        self.below = np.concatenate([half, np.zeros((n, 1))], axis=1)  # (n, 3)
        self.above = np.concatenate([half, scene.sizes[:, 2:]], axis=1)  # (n, 3)
        self.goal_lo, self.goal_hi = self.goal - self.below, self.goal + self.above
        t = scene.table
        self.goal_inside = (  # transition.on_table of the goal boxes: fixed for the episode
            (self.goal_lo[:, 0] >= -TOL)
            & (self.goal_lo[:, 1] >= -TOL)
            & (self.goal_hi[:, 0] <= t.width + TOL)
            & (self.goal_hi[:, 1] <= t.total_depth + TOL)
        )
        self.on_floor = np.abs(self.goal[:, 2]) <= TOL
        self.others = ~np.eye(n, dtype=bool)  # [s, k]: k is not s
        self.all = np.arange(n)

    def free(self, lo: np.ndarray, hi: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(m,) whether objects `rows` are graspable: nothing rests on them, not surrounded."""
        (lx, ly, lz), (hx, hy, hz) = lo.T, hi.T  # (n,) each; subjects s are rows, others k columns
        others = self.others[rows]  # (m, n)
        lx_s, ly_s = lx[rows, None], ly[rows, None]
        hx_s, hy_s, hz_s = hx[rows, None], hy[rows, None], hz[rows, None]
        # geometry.rests_on: k covers s when k's bottom is at s's top and k's footprint centre on it.
        cx, cy = (lx + hx) / 2, (ly + hy) / 2
        on = (np.abs(lz - hz_s) <= TOL) & others
        on &= (cx >= lx_s - TOL) & (cx <= hx_s + TOL) & (cy >= ly_s - TOL) & (cy <= hy_s + TOL)
        covered = on.any(axis=1)
        # "Surrounded" is the world's own predicate (geometry.side_cover), not a copy:
        # every side of subject s is blocked by some object other than s.
        cover = geometry.side_cover(lo[rows], hi[rows], lo, hi, self.clearance)  # (m, n, 4)
        surrounded = (cover & others[:, :, None]).any(axis=1).all(axis=-1)
        return ~covered & ~surrounded

    def targets(self, pos: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """((m,) `move(i, goal_i)` is legal with objects at `pos`, (m,) i is free) for i in `rows`.

        `rows` default to every object.
        """
        rows = self.all if rows is None else rows
        lo, hi = pos - self.below, pos + self.above
        free = self.free(lo, hi, rows)
        others = self.others[rows]
        # geometry.intersects of i's goal box (row) with every other current box j (column).
        goal_lo, goal_hi = self.goal_lo[rows], self.goal_hi[rows]
        hit = others.copy()
        for a in range(3):
            hit &= np.minimum(goal_hi[:, a, None], hi[:, a]) - np.maximum(goal_lo[:, a, None], lo[:, a]) > TOL
        clear = ~hit.any(axis=1)
        # geometry.supporters, per goal: exactly one object other than i carries it.
        goal = self.goal[rows]
        gx, gy, gz = goal[:, 0, None], goal[:, 1, None], goal[:, 2, None]
        carry = (np.abs(hi[:, 2] - gz) <= TOL) & others
        carry &= (gx >= lo[:, 0] - TOL) & (gx <= hi[:, 0] + TOL)
        carry &= (gy >= lo[:, 1] - TOL) & (gy <= hi[:, 1] + TOL)
        supported = self.on_floor[rows] | (np.count_nonzero(carry, axis=1) == 1)
        return free & self.goal_inside[rows] & clear & supported, free

    def candidates(self, pos: np.ndarray) -> np.ndarray:
        """(n, 2) moves worth considering at `pos`: column 0 target, column 1 intermediate.

        A target move is a candidate when it is legal and the object is not already
        at its goal (that move would do nothing); an intermediate move when the
        object is free (whether a pose exists is decided for the chosen candidate
        only: the pose scan is the expensive part).
        """
        target, free = self.targets(pos)
        at_goal = np.abs(pos - self.goal).max(axis=1) <= GOAL_TOL
        return np.stack([target & ~at_goal, free], axis=1)
