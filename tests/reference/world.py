"""The world's rules (DESIGN.md section 2), one object at a time, in plain Python.

This is the test suite's second opinion on `pantry.world`: written from the
design document, not from pantry's code, with no numpy and no batching, so
that a reader can check each rule against the sentence it comes from. It is
slow (clarity first); tests and benchmarks use it as the independent reference.

A box is a pair of corners `(lo, hi)`, each a tuple `(x, y, z)`. A pose is
`(x, y, z)`: the centre of the footprint and the height of the bottom face.
"""

from __future__ import annotations

from dataclasses import dataclass

TOL = 1e-9  # DESIGN.md: touching faces are not intersecting, within this tolerance
GOAL_TOL = 1e-6  # DESIGN.md: at goal when every coordinate is within this


@dataclass(frozen=True)
class RefTable:
    """The work area `[0, width] x [0, depth]` plus the staging strip behind it."""

    width: float = 0.8
    depth: float = 0.6
    staging_depth: float = 0.3
    gripper_clearance: float = 0.03


@dataclass
class RefState:
    """Sizes, current poses and goal poses as lists of 3-tuples of floats."""

    sizes: list[tuple[float, float, float]]
    pos: list[tuple[float, float, float]]
    goal: list[tuple[float, float, float]]
    table: RefTable = RefTable()

    @classmethod
    def of(cls, sizes, pos, goal, table: RefTable | None = None) -> RefState:
        """A state from any nested sequences (numpy arrays included), as plain floats."""

        def rows(a):
            return [tuple(float(v) for v in row) for row in a]

        return cls(rows(sizes), rows(pos), rows(goal), table or RefTable())

    @property
    def n(self) -> int:
        return len(self.sizes)

    def at_goals(self) -> RefState:
        """The solved state: every object at its goal."""
        return RefState(self.sizes, list(self.goal), self.goal, self.table)

    def with_pose(self, i: int, pose) -> RefState:
        """The same state with object i at `pose` (the others stay)."""
        pos = list(self.pos)
        pos[i] = tuple(float(v) for v in pose)
        return RefState(self.sizes, pos, self.goal, self.table)


def box(pose, size):
    """Corners (lo, hi) of a box of `size` standing at `pose`."""
    x, y, z = pose
    sx, sy, sz = size
    return (x - sx / 2, y - sy / 2, z), (x + sx / 2, y + sy / 2, z + sz)


def boxes(state: RefState) -> list:
    return [box(state.pos[i], state.sizes[i]) for i in range(state.n)]


def overlap_1d(lo_a: float, hi_a: float, lo_b: float, hi_b: float) -> float:
    """How far two intervals overlap (negative: the gap between them)."""
    return min(hi_a, hi_b) - max(lo_a, lo_b)


def footprint_gap(a, b) -> float:
    """Gap between two footprints: the larger of the x and y gaps (negative: they overlap)."""
    (lo_a, hi_a), (lo_b, hi_b) = a, b
    return max(
        -overlap_1d(lo_a[0], hi_a[0], lo_b[0], hi_b[0]), -overlap_1d(lo_a[1], hi_a[1], lo_b[1], hi_b[1])
    )


def intersect(a, b) -> bool:
    """Two boxes share volume: they overlap by more than TOL along every axis."""
    (lo_a, hi_a), (lo_b, hi_b) = a, b
    return all(overlap_1d(lo_a[k], hi_a[k], lo_b[k], hi_b[k]) > TOL for k in range(3))


def inside_table(b, table: RefTable) -> bool:
    """The footprint lies inside the table: work area plus staging strip."""
    lo, hi = b
    return (
        lo[0] >= -TOL
        and lo[1] >= -TOL
        and hi[0] <= table.width + TOL
        and hi[1] <= table.depth + table.staging_depth + TOL
    )


def carries(lower, pose) -> bool:
    """Box `lower` would carry a box whose bottom-face centre is `pose`."""
    lo, hi = lower
    x, y, z = pose
    level = abs(z - hi[2]) <= TOL
    centred = lo[0] - TOL <= x <= hi[0] + TOL and lo[1] - TOL <= y <= hi[1] + TOL
    return level and centred


def rests_on(state: RefState, i: int, j: int) -> bool:
    """Object i rests on object j: its bottom at j's top, its footprint centre on j's top face."""
    return i != j and carries(box(state.pos[j], state.sizes[j]), state.pos[i])


def carriers_of(state: RefState, pose, skip: int) -> list[int]:
    """The objects other than `skip` that would carry a box at `pose`."""
    return [j for j in range(state.n) if j != skip and carries(box(state.pos[j], state.sizes[j]), pose)]


def configuration_problem(state: RefState) -> str | None:
    """Why the current poses are not a valid configuration, or None when they are."""
    bs = boxes(state)
    for i in range(state.n):
        if not inside_table(bs[i], state.table):
            return f"object {i} is not inside the table"
    for i in range(state.n):
        for j in range(i + 1, state.n):
            if intersect(bs[i], bs[j]):
                return f"objects {i} and {j} intersect"
    for i in range(state.n):
        if abs(state.pos[i][2]) <= TOL:
            continue  # on the table
        if len(carriers_of(state, state.pos[i], skip=i)) != 1:
            return f"object {i} does not rest on exactly one object"
    return None


# The four sides of a footprint. For side "+x" a neighbour must overlap the
# subject's y extent and stand beyond its +x face; `gap` is how far beyond.
SIDES = ("+x", "-x", "+y", "-y")


def side_gap(subject, other, side: str) -> tuple[float, float]:
    """(overlap along the side, gap beyond the side) between two boxes' footprints."""
    (lo_s, hi_s), (lo_o, hi_o) = subject, other
    if side == "+x":
        return overlap_1d(lo_s[1], hi_s[1], lo_o[1], hi_o[1]), lo_o[0] - hi_s[0]
    if side == "-x":
        return overlap_1d(lo_s[1], hi_s[1], lo_o[1], hi_o[1]), lo_s[0] - hi_o[0]
    if side == "+y":
        return overlap_1d(lo_s[0], hi_s[0], lo_o[0], hi_o[0]), lo_o[1] - hi_s[1]
    return overlap_1d(lo_s[0], hi_s[0], lo_o[0], hi_o[0]), lo_s[1] - hi_o[1]


def blocks_side(subject, other, side: str, clearance: float) -> bool:
    """`other` stands on `side` of `subject`, closer than the gripper's clearance.

    DESIGN.md: an overlapping height range, an overlapping extent along that side,
    and closer than `gripper_clearance`. Touching (gap 0, within TOL) counts; a box
    that intersects the subject (a negative gap) is not beside it.
    """
    height = overlap_1d(subject[0][2], subject[1][2], other[0][2], other[1][2])
    along, gap = side_gap(subject, other, side)
    return height > TOL and along > TOL and -TOL <= gap < clearance


def is_surrounded(bs: list, i: int, clearance: float) -> bool:
    """Every one of i's four sides is blocked by some other box (table edges do not count)."""
    for side in SIDES:
        if not any(blocks_side(bs[i], bs[k], side, clearance) for k in range(len(bs)) if k != i):
            return False
    return True


def surrounded_list(bs: list, clearance: float) -> list[bool]:
    return [is_surrounded(bs, i, clearance) for i in range(len(bs))]


def is_free(state: RefState, i: int) -> bool:
    """Graspable: nothing rests on i and i is not surrounded."""
    if any(rests_on(state, k, i) for k in range(state.n)):
        return False
    return not is_surrounded(boxes(state), i, state.table.gripper_clearance)


def move_problem(state: RefState, i: int, pose) -> str | None:
    """Why `move(i, pose)` is illegal, or None when it is legal."""
    if not 0 <= i < state.n:
        return f"object {i} does not exist"
    if not is_free(state, i):
        return f"object {i} is not free"
    new = box(pose, state.sizes[i])
    if not inside_table(new, state.table):
        return f"object {i} would not be inside the table"
    for k in range(state.n):
        if k != i and intersect(new, box(state.pos[k], state.sizes[k])):
            return f"object {i} would intersect object {k}"
    if abs(pose[2]) > TOL and len(carriers_of(state, pose, skip=i)) != 1:
        return f"object {i} would not rest on exactly one object"
    return None


def at_goal(state: RefState, i: int) -> bool:
    return all(abs(state.pos[i][k] - state.goal[i][k]) <= GOAL_TOL for k in range(3))
