"""Which moves the world allows in a state, for every object at once, fast.

`move_violation` checks one move and says why it fails; the policies need the
answer for one object or for all of them in every step of their hot path.
`LegalMoves` evaluates the same conditions (DESIGN.md section 2, "A move", as
`pantry.world.transition` and `pantry.world.geometry` implement them, with the same
tolerances) for a set of subject objects at once, and keeps what is fixed for an
episode (sizes, goal boxes). Tests check it against `move_violation`, `Scene.free`
and the independent reference (tests/reference) on random play and on touching boxes.

Every pairwise condition the world tests has the form `d > c` for a difference
`d = fl(a_k - b_s)` of a number of object k and a number of subject s, once it is
rewritten with three exact identities of floating point:

- `min(a1, a2) - max(b1, b2) > c` (an overlap) holds if and only if every
  `fl(ai - bj) > c`: rounding is monotone and min / max pick one of their inputs;
- `a >= b` holds if and only if `fl(a - b) >= 0`, and `fl(b - a)` is `-fl(a - b)`
  (so `|d| <= c` and `d < c` become comparisons of negated columns);
- `x >= c` holds if and only if `x > nextafter(c, -inf)`.

So a state costs one (m, n, COLUMNS) subtraction of per-object columns, one
comparison with a row of thresholds and a few reductions over groups of six
columns, instead of a few dozen small array operations per condition: the answers
are the world's exactly, not within a tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantry.world import Scene
from pantry.world.geometry import GOAL_TOL, TOL

# Per-object numbers a state is described by, each also negated (offset +12):
# lo (0-2), hi (3-5), footprint centre cx, cy (6, 7), lo_x - TOL, lo_y - TOL (8, 9),
# hi_x + TOL, hi_y + TOL (10, 11); then, fixed for an episode, the goal box's
# lo (24-26), hi (27-29), its pose (30-32), each negated (+9: 33-41).
_LO, _HI, _C, _LT, _HT, _NEG = 0, 3, 6, 8, 10, 12
_GLO, _GHI, _GOAL, _GNEG = 24, 27, 30, 9
_STATE_COLUMNS, _ALL_COLUMNS = 24, 42
_X, _Y, _Z = 0, 1, 2
_SIDE_GROUPS = slice(1, 5)  # the condition groups "k blocks side +x, -x, +y, -y of s"


def _neg(column: int) -> int:
    return column + (_NEG if column < _STATE_COLUMNS else _GNEG)


_AT_LEAST = np.nextafter(-TOL, -np.inf)  # d >= -TOL as d > _AT_LEAST
_NON_NEGATIVE = np.nextafter(0.0, -1.0)  # d >= 0 as d > _NON_NEGATIVE


def _conditions(clearance: float) -> list[tuple[int, int, float]]:
    """(column of k, column of s, threshold c): `fl(k - s) > c`, in 7 groups of 6 that all must hold.

    Group 0: k rests on s (geometry.rests_on); 1-4: k blocks side +x, -x, +y, -y of s
    (geometry.side_cover); 5: k intersects s's goal box (geometry.intersects);
    6: k carries s at its goal (geometry.supporters).
    """
    neg = _neg
    lo, hi = (lambda a: _LO + a), (lambda a: _HI + a)

    def level(k: int, s: int) -> list[tuple[int, int, float]]:  # |fl(k - s)| <= TOL
        return [(k, s, _AT_LEAST), (neg(k), neg(s), _AT_LEAST)]

    def within(k: int, s_low: int, s_high: int) -> list[tuple[int, int, float]]:  # s_low <= k <= s_high
        return [(k, s_low, _NON_NEGATIVE), (neg(k), neg(s_high), _NON_NEGATIVE)]

    def overlap(a: int) -> list[tuple[int, int, float]]:  # the boxes of k and s share axis a by > TOL
        return [(hi(a), lo(a), TOL), (neg(lo(a)), neg(hi(a)), TOL)]

    def near(a: int, plus: bool) -> list[tuple[int, int, float]]:  # the gap past a face: [-TOL, clearance)
        if plus:  # gap lo_k - hi_s
            return [(lo(a), hi(a), _AT_LEAST), (neg(lo(a)), neg(hi(a)), -clearance)]
        return [(neg(hi(a)), neg(lo(a)), _AT_LEAST), (hi(a), lo(a), -clearance)]  # gap lo_s - hi_k

    rests = level(_LO + _Z, _HI + _Z) + within(_C, _LT, _HT) + within(_C + 1, _LT + 1, _HT + 1)
    sides = []
    for a, other in ((_X, _Y), (_Y, _X)):  # a side along x needs overlapping y and z extents
        for plus in (True, False):
            sides += near(a, plus) + overlap(other) + overlap(_Z)
    goal = []
    for a in (_X, _Y, _Z):
        goal += [(hi(a), _GLO + a, TOL), (neg(lo(a)), neg(_GHI + a), TOL)]
    # geometry.supporters: |hi_z - goal_z| <= TOL, lo - TOL <= goal <= hi + TOL in x and y,
    # written as goal - (lo - TOL) >= 0 and (hi + TOL) - goal >= 0.
    carry = level(_HI + _Z, _GOAL + _Z)
    for a in (_X, _Y):
        carry += [(neg(_LT + a), neg(_GOAL + a), _NON_NEGATIVE), (_HT + a, _GOAL + a, _NON_NEGATIVE)]
    return rests + sides + goal + carry


@dataclass(frozen=True)
class Relations:
    """A state's pairwise conditions: per object its numbers (n, 42: `_conditions`' columns),
    per subject s and other object k whether k meets each condition group (n, n, 7)."""

    numbers: np.ndarray
    pairs: np.ndarray
    counts: np.ndarray  # (n, 7) int: per subject, how many others meet each group


class LegalMoves:
    """The legal target moves and graspable objects of states of one scene (fixed sizes and goals)."""

    def __init__(self, scene: Scene) -> None:
        n = scene.n
        self.goal = scene.goal.copy()
        half = scene.sizes[:, :2] / 2
        # lo = pos - below, hi = pos + above: the very expressions of geometry.box_corners.
        self.below = np.concatenate([half, np.zeros((n, 1))], axis=1)  # (n, 3)
        self.above = np.concatenate([half, scene.sizes[:, 2:]], axis=1)  # (n, 3)
        goal_lo, goal_hi = self.goal - self.below, self.goal + self.above
        t = scene.table
        self.goal_inside = (  # transition.on_table of the goal boxes: fixed for the episode
            (goal_lo[:, 0] >= -TOL)
            & (goal_lo[:, 1] >= -TOL)
            & (goal_hi[:, 0] <= t.width + TOL)
            & (goal_hi[:, 1] <= t.total_depth + TOL)
        )
        self.on_floor = np.abs(self.goal[:, 2]) <= TOL
        self.others = ~np.eye(n, dtype=bool)  # [s, k]: k is not s
        self.all = np.arange(n)
        self._others = self.others[:, :, None]  # (n, n, 1): against every condition group
        self._goal_extent = (goal_hi - goal_lo > TOL).all(axis=1)  # overlap's own-extent terms
        self._thin_goals = not self._goal_extent.all()
        self._numbers = np.empty((n, _ALL_COLUMNS))  # (n, 42): state columns per step, goal ones now
        fixed = np.concatenate([goal_lo, goal_hi, self.goal], axis=1)  # (n, 9)
        self._numbers[:, _GLO:] = np.concatenate([fixed, -fixed], axis=1)
        k_cols, s_cols, limits = zip(*_conditions(scene.table.gripper_clearance), strict=True)
        self._k, self._s = np.array(k_cols), np.array(s_cols)
        self._limits = np.array(limits)  # (42,)
        self._fixed = ON_FLOOR * self.on_floor + GOAL_INSIDE * self.goal_inside  # (n,) offsets into _ANSWERS

    def relations(self, pos: np.ndarray) -> Relations:
        """The pairwise conditions of the state with the objects at `pos` (what `candidates_of`
        answers from and `moved` carries on from)."""
        pairs = np.ascontiguousarray(self._relations(pos, None))  # the reduction leaves it strided
        return Relations(self._numbers.copy(), pairs, pairs.sum(axis=1))

    @staticmethod
    def scan_terms(relations: Relations, node: int) -> tuple[np.ndarray, np.ndarray]:
        """What an intermediate-pose scan for `node` needs of the state (`intermediate_pose`'s
        `terms`): which objects are surrounded, (n,), and which sides of each the others less
        `node` block, (n, 4); sides are the condition groups "k blocks side +x, -x, +y, -y of
        s", geometry.side_cover's."""
        blockers = relations.counts[:, _SIDE_GROUPS]  # (n, 4) objects blocking each side
        before = (blockers > 0).all(axis=1)
        base = blockers - relations.pairs[:, node, _SIDE_GROUPS] > 0
        return before, base

    def moved(self, relations: Relations, pos: np.ndarray, node: int) -> Relations:
        """`relations(pos)`, given the `relations` of a state that differs from `pos` in the
        pose of object `node` only.

        A pair's conditions depend on its two objects alone, so only the pairs of `node`
        change: its numbers, its row (it as the subject) and its column (it as the other
        object) are worked out anew with the same operations, O(n) instead of O(n^2) (a
        lookahead plays dozens of states a step, each one move from the last).
        """
        numbers = relations.numbers.copy()
        row_numbers = numbers[node]
        lo, hi = row_numbers[_LO:_HI], row_numbers[_HI:_C]
        np.subtract(pos[node], self.below[node], out=lo)  # `_fill`'s operations on one row
        np.add(pos[node], self.above[node], out=hi)
        centre = np.add(lo[:2], hi[:2], out=row_numbers[_C:_LT])
        centre /= 2
        np.subtract(lo[:2], TOL, out=row_numbers[_LT:_HT])
        np.add(hi[:2], TOL, out=row_numbers[_HT:_NEG])
        np.negative(row_numbers[:_NEG], out=row_numbers[_NEG:_STATE_COLUMNS])
        if self._thin_goals or (numbers[:, _HI:_C] - numbers[:, _LO:_HI]).min() <= TOL:
            return self.relations(pos)  # rare thin boxes: the full form's extent mask
        n = len(numbers)
        row = np.subtract(numbers[:, self._k], row_numbers[self._s]) > self._limits  # (n k, 42)
        col = np.subtract(row_numbers[self._k], numbers[:, self._s]) > self._limits  # (n s, 42)
        row = row.reshape(n, 7, 6).all(axis=-1) & self._others[node]  # (n k, 7)
        col = col.reshape(n, 7, 6).all(axis=-1) & self._others[:, node]  # (n s, 7)
        pairs = relations.pairs.copy()
        counts = relations.counts + col  # a subject's count changes by its pair with `node`
        counts -= pairs[:, node]
        pairs[node] = row
        pairs[:, node] = col
        counts[node] = row.sum(axis=0)
        return Relations(numbers, pairs, counts)

    def _relations(self, pos: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """(m, n, 7) which other objects k meet each condition group of `_conditions` for the
        subjects s in `rows` (None: every object)."""
        numbers = self._numbers
        lo, hi = numbers[:, _LO:_HI], numbers[:, _HI:_C]
        np.subtract(pos, self.below, out=lo)
        np.add(pos, self.above, out=hi)
        centre = np.add(lo[:, :2], hi[:, :2], out=numbers[:, _C:_LT])
        centre /= 2  # (lo + hi) / 2, geometry.rests_on's centre
        np.subtract(lo[:, :2], TOL, out=numbers[:, _LT:_HT])
        np.add(hi[:, :2], TOL, out=numbers[:, _HT:_NEG])
        np.negative(numbers[:, :_NEG], out=numbers[:, _NEG:_STATE_COLUMNS])
        k = numbers[:, self._k]  # (n, 42)
        s = numbers[:, self._s] if rows is None else numbers[rows][:, self._s]  # (m, 42)
        holds = np.subtract(k, s[:, None]) > self._limits  # (m, n, 42)
        groups = holds.reshape(len(s), len(k), 7, 6).all(axis=-1)  # (m, n, 7)
        groups &= self._others if rows is None else self._others[rows]
        # The own-extent terms of the overlaps: true for any box thicker than TOL.
        if self._thin_goals or (hi - lo).min() <= TOL:
            groups &= _extent_mask(hi - lo > TOL, self._goal_extent, self.all if rows is None else rows)
        return groups

    def free(self, pos: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """(m,) whether objects `rows` (default all) are graspable: nothing rests on them, not surrounded."""
        return self.targets(pos, rows)[1]

    def targets(self, pos: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """((m,) `move(i, goal_i)` is legal with objects at `pos`, (m,) i is free) for i in `rows`.

        `rows` default to every object.
        """
        answer = _ANSWERS[self._code(pos, rows)]  # (m, 2)
        return answer[:, 0], answer[:, 1]

    def candidates(self, pos: np.ndarray) -> np.ndarray:
        """(n, 2) moves worth considering at `pos`: column 0 target, column 1 intermediate.

        A target move is a candidate when it is legal and the object is not already
        at its goal (that move would do nothing); an intermediate move when the
        object is free (whether a pose exists is decided for the chosen candidate
        only: the pose scan is the expensive part).
        """
        return self._candidates(np.count_nonzero(self._relations(pos, None), axis=1), pos)

    def candidates_of(self, relations: Relations, pos: np.ndarray) -> np.ndarray:
        """`candidates(pos)` from the state's `relations` (`relations` or `moved`)."""
        return self._candidates(relations.counts, pos)

    def _candidates(self, counts: np.ndarray, pos: np.ndarray) -> np.ndarray:
        code = np.minimum(counts, _CLIP) @ _WEIGHTS + self._fixed
        at_goal = np.abs(pos - self.goal).max(axis=1) <= GOAL_TOL
        return _ANSWERS[code + AT_GOAL * at_goal]

    def _code(self, pos: np.ndarray, rows: np.ndarray | None) -> np.ndarray:
        """(m,) the index into `_ANSWERS` of each subject in `rows` (None: all): its condition
        counts and its fixed facts."""
        return self._code_of(self._relations(pos, rows), self._fixed if rows is None else self._fixed[rows])

    @staticmethod
    def _code_of(relations: np.ndarray, fixed: np.ndarray) -> np.ndarray:
        counts = np.minimum(np.count_nonzero(relations, axis=1), _CLIP)  # (m, 7)
        return counts @ _WEIGHTS + fixed


# A subject's answers depend on the state only through how many other objects meet
# each condition group (whether any for groups 0-5, whether exactly one carries its
# goal for group 6), and on facts fixed for an episode (its goal is on the floor,
# inside the table) or cheap per state (it is at its goal). `_ANSWERS` holds
# (target move is legal [and not at the goal], free) for every combination, built
# once from the rule written plainly; a state's answers are one look-up.
_CLIP = np.array([1, 1, 1, 1, 1, 1, 2])  # group 6: none, one, more than one carrier
_WEIGHTS = np.array([1, 2, 4, 8, 16, 32, 64])
ON_FLOOR, GOAL_INSIDE, AT_GOAL = 256, 512, 1024  # bits above the counts (group 6 takes two)


def _answer(code: int) -> tuple[bool, bool]:
    some = [bool(code >> g & 1) for g in range(6)]  # some other object meets group g
    carriers = code >> 6 & 3
    on_floor, inside, at_goal = bool(code & ON_FLOOR), bool(code & GOAL_INSIDE), bool(code & AT_GOAL)
    free = not some[0] and not all(some[1:5])  # nothing on it and some side open
    supported = on_floor or carriers == 1
    return free and inside and not some[5] and supported and not at_goal, free


_ANSWERS = np.array([_answer(code) for code in range(2 * AT_GOAL)], dtype=bool)  # (2048, 2)


def _extent_mask(extent: np.ndarray, goal_extent: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """(m, n, 7) the own-extent terms of the overlaps, for boxes thinner than TOL on some axis.

    A side along x needs k and s to have y and z extents, along y x and z extents;
    the goal test needs k's every extent and the goal box's.
    """
    m, n = len(rows), len(extent)
    goal_extent = goal_extent[rows]
    yz, xz = extent[:, 1] & extent[:, 2], extent[:, 0] & extent[:, 2]
    mask = np.ones((m, n, 7), dtype=bool)
    for g, both in ((1, yz), (2, yz), (3, xz), (4, xz)):
        mask[:, :, g] = both[rows][:, None] & both[None, :]
    mask[:, :, 5] = goal_extent[:, None] & extent.all(axis=1)[None, :]
    return mask
