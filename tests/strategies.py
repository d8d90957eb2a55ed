"""Hypothesis strategies for valid states with stacks, touching and near-touching boxes.

Random sampling (as `pantry generate` does it) keeps a `min_gap` between table
objects and almost never puts two faces within a hair of each other or exactly at
the gripper's clearance, which is where predicates like "surrounded" go wrong.
These states are built to sit on those edges: objects are placed beside an
anchor box (one already placed, or a goal box) at a gap drawn from a list of
boundary values, stacked on open tops, or put at their goal.

Validity is checked with the reference (`tests.reference`), never with pantry.
"""

from __future__ import annotations

import random

from hypothesis import strategies as st

from tests.reference.generator import YCB
from tests.reference.world import TOL, RefState, RefTable, box, carriers_of, configuration_problem, intersect

CUBES = {  # conf/world/objects/cubes.yaml
    "small_cube": (0.04, 0.04, 0.04),
    "medium_cube": (0.06, 0.06, 0.06),
    "large_cube": (0.09, 0.09, 0.09),
}
CATALOGS = {"ycb": YCB, "cubes": CUBES}

CLEARANCE = RefTable().gripper_clearance
# Gaps between faces: touching (within TOL either way), hair-thin, and the clearance's edges.
EDGE_GAPS = (
    0.0,
    1e-12,
    -1e-12,
    5e-10,
    -5e-10,
    2e-9,
    1e-6,
    0.005,
    0.01,
    CLEARANCE - 1e-6,
    CLEARANCE - 2e-9,
    CLEARANCE + 2e-9,
    CLEARANCE + 1e-6,
    0.05,
)


def _place(rng: random.Random, sizes, i: int, placed: dict, anchors: list, focus, side, table, work_only):
    """One pose for object i that keeps `placed` valid, or None after a few tries.

    `focus` is one box that objects crowd around (so that some get surrounded);
    with `side` given (0..3: +x, -x, +y, -y) the first tries go beside it there.
    """
    sx, sy, sz = sizes[i]
    depth = table.depth if work_only else table.depth + table.staging_depth
    for attempt in range(40):
        mode = 0.5 if side is not None and attempt < 10 else rng.random()
        tops = [j for j in placed if not any(carriers_of_one(placed, sizes, k, j) for k in placed)]
        if mode < 0.25 and tops:
            j = rng.choice(tops)
            lo, hi = box(placed[j], sizes[j])
            # centre on j's top face, sometimes exactly on its edge
            x = rng.choice([lo[0], hi[0], rng.uniform(lo[0], hi[0])])
            y = rng.choice([lo[1], hi[1], rng.uniform(lo[1], hi[1])])
            pose = (x, y, hi[2])
        elif mode < 0.8 and (anchors or focus):
            lo, hi = focus if focus and mode < 0.55 else rng.choice(anchors or [focus])
            gap = rng.choice(EDGE_GAPS)
            side = side if side is not None and attempt < 10 else rng.randrange(4)
            base = rng.choice([0.0, lo[2]]) if lo[2] > 0 else 0.0
            if side < 2:  # beside the anchor along x, overlapping its y extent
                x = hi[0] + gap + sx / 2 if side == 0 else lo[0] - gap - sx / 2
                y = rng.uniform(lo[1] - sy / 2, hi[1] + sy / 2)
            else:
                y = hi[1] + gap + sy / 2 if side == 2 else lo[1] - gap - sy / 2
                x = rng.uniform(lo[0] - sx / 2, hi[0] + sx / 2)
            pose = (x, y, base)
        else:
            pose = (rng.uniform(sx / 2, table.width - sx / 2), rng.uniform(sy / 2, depth - sy / 2), 0.0)
        if _fits(pose, i, sizes, placed, table, depth):
            return pose
    return None


def carriers_of_one(placed: dict, sizes, k: int, j: int) -> bool:
    """Object k (placed) rests on object j (placed)."""
    if k == j:
        return False
    lo, hi = box(placed[j], sizes[j])
    x, y, z = placed[k]
    return abs(z - hi[2]) <= TOL and lo[0] - TOL <= x <= hi[0] + TOL and lo[1] - TOL <= y <= hi[1] + TOL


def _fits(pose, i: int, sizes, placed: dict, table: RefTable, depth: float) -> bool:
    lo, hi = box(pose, sizes[i])
    if lo[0] < -TOL or lo[1] < -TOL or hi[0] > table.width + TOL or hi[1] > depth + TOL:
        return False
    new = (lo, hi)
    if any(intersect(new, box(placed[j], sizes[j])) for j in placed):
        return False
    if abs(pose[2]) > TOL:
        order = sorted(placed)
        probe = RefState(
            [sizes[j] for j in order], [placed[j] for j in order], [placed[j] for j in order], table
        )
        if len(carriers_of(probe, pose, skip=-1)) != 1:
            return False
    return True


def configuration(rng: random.Random, sizes, table: RefTable, anchors=(), keep=None, work_only=True):
    """Poses for every object, or None. `keep[i]`: a pose to try first (its goal)."""
    placed: dict[int, tuple] = {}
    order = list(range(len(sizes)))
    # objects kept at a raised goal need their carrier first: place low goals first
    if keep is not None:
        order.sort(key=lambda i: keep[i][2] if keep[i] is not None else 0.0)
    focus = rng.choice(list(anchors)) if anchors and rng.random() < 0.5 else None
    crowd = [0, 1, 2, 3] if rng.random() < 0.5 else []  # wall the focus in on four sides
    rng.shuffle(crowd)
    for i in order:
        own = [box(placed[j], sizes[j]) for j in placed]
        if focus is None and own:
            focus = own[0]
        if keep is not None and keep[i] is not None and _fits(keep[i], i, sizes, placed, table, table.depth):
            placed[i] = keep[i]
            continue
        side = crowd.pop() if crowd and focus else None
        pose = _place(rng, sizes, i, placed, [*own, *anchors], focus, side, table, work_only)
        if pose is None:
            return None
        placed[i] = pose
    return [placed[i] for i in range(len(sizes))]


GOAL_OFFSETS = (0.0, 0.0, 0.0, 5e-7, -5e-7, 2e-6, 1e-4)


def _near(rng: random.Random, pose: tuple) -> tuple:
    """`pose`, or `pose` moved along x or y by one of GOAL_OFFSETS."""
    offset = [0.0, 0.0, 0.0]
    offset[rng.randrange(2)] = rng.choice(GOAL_OFFSETS)
    return tuple(p + d for p, d in zip(pose, offset))


@st.composite
def edge_states(draw, max_n: int = 20, catalogs=("ycb", "cubes")) -> tuple[list[str], RefState]:
    """(object types, a valid state) whose boxes touch, nearly touch and stack."""
    catalog = CATALOGS[draw(st.sampled_from(catalogs))]
    # Everything else comes from one seed: hypothesis's own draws of n favour tiny scenes
    # here, and a seed keeps the input small (a failure prints it).
    rng = random.Random(draw(st.integers(0, 2**32 - 1)))
    n = rng.randint(1, max_n)
    p_goal = draw(st.sampled_from([0.0, 0.3, 0.7]))
    table = RefTable()
    names = sorted(catalog)
    types = [rng.choice(names) for _ in range(n)]
    sizes = [catalog[t] for t in types]
    while True:
        goal = configuration(rng, sizes, table)
        pos = None
        if goal is not None:
            # at the goal, or a hair off it (around the 1e-6 at-goal tolerance)
            keep = [_near(rng, goal[i]) if rng.random() < p_goal else None for i in range(n)]
            anchors = [box(goal[i], sizes[i]) for i in range(n)]
            pos = configuration(rng, sizes, table, anchors=anchors, keep=keep, work_only=False)
        if pos is not None:
            state = RefState(list(sizes), pos, goal, table)
            if configuration_problem(state) is None and configuration_problem(state.at_goals()) is None:
                return types, state
        if n > 1:  # too dense (or a rare double carrier): one object fewer
            sizes, types, n = sizes[:-1], types[:-1], n - 1
