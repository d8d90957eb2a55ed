"""The expert's labels, its move choice and its intermediate poses (DESIGN.md section 3).

Written from the design document in the plainest form: one object at a time,
recursion where the rule is recursive, and no shortcuts. Tests compare
`pantry.expert` with it; it imports nothing from pantry.

Two details the design leaves open are fixed here the way pantry fixes them,
so that both pick the same pose when several qualify (they are conventions,
not rules): the scan grids are anchored at the low edge of the area they
cover with `grid_step` spacing (the staging strip is scanned from its far row
toward the work area, each row left to right; the whole-table grid row by row
from y = 0), and "keep at least `gripper_clearance` from a goal box" measures
the gap between footprints as the larger of the x gap and the y gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from tests.reference.world import (
    TOL,
    RefState,
    at_goal,
    box,
    boxes,
    carriers_of,
    footprint_gap,
    inside_table,
    intersect,
    is_free,
    is_surrounded,
    move_problem,
    rests_on,
    surrounded_list,
)

TARGET, LEAVE, INTERMEDIATE = 0, 1, 2  # DESIGN.md's label codes, in the paper's order


class RefNoIntermediatePose(RuntimeError):
    """No pose qualifies as an intermediate pose for the chosen object."""


class RefExpertStuck(RuntimeError):
    """No object is target or intermediate while the scene is unsolved (DESIGN.md: a bug)."""


@dataclass
class RefAnalysis:
    labels: list[int]
    open: list[bool]
    free: list[bool]
    blocks: list[bool]
    must_move: list[bool]
    surrounds: list[set[int]] = field(default_factory=list)  # surrounds[k], empty for k at its goal


def goal_box(state: RefState, k: int):
    return box(state.goal[k], state.sizes[k])


def surrounds(state: RefState, k: int, is_open: list[bool]) -> set[int]:
    """The open objects other than k that would be surrounded with k at its goal."""
    bs = boxes(state)
    bs[k] = goal_box(state, k)
    clearance = state.table.gripper_clearance
    return {m for m in range(state.n) if m != k and is_open[m] and is_surrounded(bs, m, clearance)}


def analyse(state: RefState) -> RefAnalysis:
    """Every object's label, with the facts the rules are built from."""
    n = state.n
    is_open = [not at_goal(state, i) for i in range(n)]
    free = [is_free(state, i) for i in range(n)]
    surr = [surrounds(state, k, is_open) if is_open[k] else set() for k in range(n)]
    current = boxes(state)

    blocks_memo: dict[int, bool] = {}

    def blocks(i: int) -> bool:
        if i not in blocks_memo:
            # (a) an open object's goal box intersects i's box
            a = any(is_open[k] and k != i and intersect(goal_box(state, k), current[i]) for k in range(n))
            # (b) i is open and some open object's goal move would surround it
            b = is_open[i] and any(is_open[k] and i in surr[k] for k in range(n))
            # (c) i rests on an object that must move (recursion goes down the stack)
            c = any(rests_on(state, i, j) and must_move(j) for j in range(n))
            blocks_memo[i] = a or b or c
        return blocks_memo[i]

    def must_move(j: int) -> bool:
        return is_open[j] or blocks(j)

    labels = []
    for i in range(n):
        if is_open[i] and free[i] and not surr[i] and move_problem(state, i, state.goal[i]) is None:
            ok = True
            if abs(state.goal[i][2]) > TOL:
                (c,) = carriers_of(state, state.goal[i], skip=i)  # legal: exactly one carrier
                ok = at_goal(state, c) and not must_move(c)
            if ok:
                labels.append(TARGET)
                continue
        labels.append(INTERMEDIATE if free[i] and blocks(i) else LEAVE)
    return RefAnalysis(
        labels=labels,
        open=is_open,
        free=free,
        blocks=[blocks(i) for i in range(n)],
        must_move=[must_move(i) for i in range(n)],
        surrounds=surr,
    )


def choose(state: RefState, labels: list[int]) -> tuple[int, int]:
    """(node, kind): the target with the lowest goal z, else the highest intermediate."""
    targets = [i for i in range(state.n) if labels[i] == TARGET]
    if targets:
        return min(targets, key=lambda i: (state.goal[i][2], i)), TARGET
    parked = [i for i in range(state.n) if labels[i] == INTERMEDIATE]
    if parked:
        return min(parked, key=lambda i: (-state.pos[i][2], i)), INTERMEDIATE
    raise RefExpertStuck("no object is target or intermediate in an unsolved state")


def grid_axis(low: float, high: float, step: float) -> list[float]:
    """`low, low + step, ...` up to `high` (within TOL); empty when high < low."""
    values = []
    k = 0
    while low + k * step <= high + TOL:
        values.append(low + k * step)
        k += 1
    return values


def staging_candidates(state: RefState, i: int, step: float) -> list[tuple[float, float]]:
    """Centres on the staging strip, far row first, each row left to right."""
    sx, sy, _ = state.sizes[i]
    t = state.table
    xs = grid_axis(sx / 2, t.width - sx / 2, step)
    ys = grid_axis(t.depth + sy / 2, t.depth + t.staging_depth - sy / 2, step)
    return [(x, y) for y in reversed(ys) for x in xs]


def table_candidates(state: RefState, i: int, step: float) -> list[tuple[float, float]]:
    """Centres anywhere on the table (work area and strip), row by row from y = 0."""
    sx, sy, _ = state.sizes[i]
    t = state.table
    xs = grid_axis(sx / 2, t.width - sx / 2, step)
    ys = grid_axis(sy / 2, t.depth + t.staging_depth - sy / 2, step)
    return [(x, y) for y in ys for x in xs]


def qualifies(state: RefState, i: int, x: float, y: float, surrounded_before: list[bool]) -> bool:
    """(x, y, 0) is an intermediate pose for i: legal, on the table, surrounds no one new,
    and clear of the goal box of every object that is not at its goal afterwards.

    Object i itself is not at its goal once parked, so its own goal box counts too.
    The caller has checked that i is free (the first condition of a legal move).
    """
    pose = (x, y, 0.0)
    new = box(pose, state.sizes[i])
    if not inside_table(new, state.table):
        return False
    for k in range(state.n):
        if k != i and intersect(new, box(state.pos[k], state.sizes[k])):
            return False
    clearance = state.table.gripper_clearance
    for k in range(state.n):
        if (k == i or not at_goal(state, k)) and footprint_gap(new, goal_box(state, k)) < clearance - TOL:
            return False
    after = surrounded_list(boxes(state.with_pose(i, pose)), clearance)
    return not any(after[m] and not surrounded_before[m] for m in range(state.n))


def intermediate_pose(state: RefState, i: int, strategy: str = "staging", step: float = 0.01):
    """The pose the expert parks object i at (DESIGN.md: `staging` or `nearest_free`)."""
    if not is_free(state, i):
        raise RefNoIntermediatePose(f"object {i} is not free")
    before = surrounded_list(boxes(state), state.table.gripper_clearance)
    if strategy == "nearest_free":
        px, py, _ = state.pos[i]
        cands = table_candidates(state, i, step)
        order = sorted(range(len(cands)), key=lambda c: (_dist(cands[c], px, py), c))
        for c in order:
            if qualifies(state, i, *cands[c], before):
                return (*cands[c], 0.0)
    elif strategy != "staging":
        raise ValueError(f"unknown strategy {strategy!r}")
    for x, y in staging_candidates(state, i, step):  # `staging`, and `nearest_free`'s fallback
        if qualifies(state, i, x, y, before):
            return (x, y, 0.0)
    raise RefNoIntermediatePose(f"no intermediate pose for object {i}")


def _dist(c: tuple[float, float], px: float, py: float) -> float:
    dx, dy = c[0] - px, c[1] - py
    return math.sqrt(dx * dx + dy * dy)


@dataclass
class RefMove:
    node: int
    kind: int
    dest: tuple[float, float, float]


def expert_move(
    state: RefState, labels: list[int] | None = None, strategy: str = "staging", step: float = 0.01
):
    """The expert's next move in `state`."""
    labels = analyse(state).labels if labels is None else labels
    node, kind = choose(state, labels)
    dest = state.goal[node] if kind == TARGET else intermediate_pose(state, node, strategy, step)
    return RefMove(node, kind, tuple(dest))


@dataclass
class RefStep:
    pos: list[tuple[float, float, float]]  # poses before the move
    labels: list[int]
    move: RefMove


def solve(state: RefState, strategy: str = "staging", step: float = 0.01) -> list[RefStep]:
    """The expert's episode from `state` until solved: one step per move.

    Raises RefNoIntermediatePose in a scene too dense to park in, and
    AssertionError if a move is illegal or the episode takes more than 2n moves
    (DESIGN.md: every object moves at most twice).
    """
    steps = []
    while not all(at_goal(state, i) for i in range(state.n)):
        assert len(steps) < 2 * state.n, "the expert took more than 2n moves"
        labels = analyse(state).labels
        move = expert_move(state, labels, strategy, step)
        problem = move_problem(state, move.node, move.dest)
        assert problem is None, problem
        steps.append(RefStep(list(state.pos), labels, move))
        state = state.with_pose(move.node, move.dest)
    return steps
