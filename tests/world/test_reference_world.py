"""pantry's world predicates agree with the independent reference on edge states.

Validity, surrounded, free and the legality of moves (to goals, to poses beside
other boxes at boundary gaps, onto tops, out of the table), object by object.
"""

from __future__ import annotations

import random

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pantry.world import Scene, Table, configuration_violation, move_violation
from tests import reference as ref
from tests.conftest import examples
from tests.reference.world import box
from tests.strategies import EDGE_GAPS, edge_states

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def probe_poses(rng: random.Random, state: ref.RefState, i: int, count: int) -> list[tuple]:
    """Poses for object i near the edges of legality: beside or on other boxes, at the rim."""
    sx, sy, _ = state.sizes[i]
    t = state.table
    poses = [state.goal[i], (sx / 2, sy / 2, 0.0), (t.width - sx / 2 + 1e-6, 0.3, 0.0)]
    for _ in range(count):
        k = rng.randrange(state.n)
        lo, hi = box(state.pos[k], state.sizes[k])
        gap = rng.choice(EDGE_GAPS)
        if rng.random() < 0.1:  # in mid-air above k: nothing carries it
            poses.append(((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] + rng.choice([0.01, 2e-9])))
        elif rng.random() < 0.3:  # on k's top, maybe at its rim
            poses.append((rng.choice([lo[0], hi[0], (lo[0] + hi[0]) / 2]), rng.uniform(lo[1], hi[1]), hi[2]))
        else:
            poses.append((hi[0] + gap + sx / 2, rng.uniform(lo[1] - sy / 2, hi[1] + sy / 2), 0.0))
    return poses


@settings(max_examples=examples(100), **SETTINGS)
@given(case=edge_states(), seed=st.integers(0, 2**32 - 1))
def test_world_predicates_agree_on_edge_states(case, seed: int) -> None:
    types, state = case
    scene = Scene(types, state.sizes, state.pos, state.goal, Table())
    assert configuration_violation(scene.sizes, scene.pos, scene.table) is None
    assert ref.configuration_problem(state) is None
    bs = ref.boxes(state)
    assert scene.surrounded().tolist() == ref.surrounded_list(bs, state.table.gripper_clearance)
    assert scene.free().tolist() == [ref.is_free(state, i) for i in range(state.n)]
    rng = random.Random(seed)
    for i in rng.sample(range(state.n), min(state.n, 4)):
        for pose in probe_poses(rng, state, i, 6):
            got = move_violation(scene, i, np.array(pose)) is None
            assert got == (ref.move_problem(state, i, pose) is None), (i, pose)


def test_touching_and_clearance_edges_by_hand() -> None:
    """Hand-derived: a cube walled in on four sides, one wall at a time moved to the edge."""
    c, clearance = 0.05, 0.03
    table = ref.RefTable()

    def walled(gap_px: float) -> bool:
        mid = (0.4, 0.3, 0.0)
        walls = [(0.4 + c + gap_px, 0.3, 0.0), (0.4 - c, 0.3, 0.0), (0.4, 0.3 + c, 0.0), (0.4, 0.3 - c, 0.0)]
        state = ref.RefState([(c, c, c)] * 5, [mid, *walls], [mid, *walls], table)
        scene = Scene(["cube"] * 5, state.sizes, state.pos, state.goal, Table())
        want = ref.is_surrounded(ref.boxes(state), 0, clearance)
        assert bool(scene.surrounded()[0]) == want
        return want

    assert walled(0.0)  # touching counts
    assert walled(1e-12)  # a hair's gap counts
    assert walled(clearance - 1e-6)  # still closer than the clearance
    assert not walled(clearance + 1e-6)  # the gripper fits
