"""The rollout's vectorised legality agrees with the independent reference on edge states.

Boxes that touch, nearly touch and sit at the gripper's clearance are where a copy
of "surrounded" drifts from the world's; these states are built to sit there.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pantry.expert import NoIntermediatePose, intermediate_pose
from pantry.expert.intermediate import scene_terms
from pantry.rollout.legal import LegalMoves
from pantry.world import Scene, Table, move_violation
from tests import reference as ref
from tests.conftest import examples
from tests.strategies import edge_states


@settings(max_examples=examples(80), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=edge_states())
def test_legal_moves_agree_with_reference_on_touching_boxes(case) -> None:
    types, state = case
    scene = Scene(types, state.sizes, state.pos, state.goal, Table())
    target, free = LegalMoves(scene).targets(scene.pos)
    assert free.tolist() == [ref.is_free(state, i) for i in range(state.n)]
    want = [ref.move_problem(state, i, state.goal[i]) is None for i in range(state.n)]
    assert target.tolist() == want


def test_touching_neighbour_walls_an_object_in_for_the_rollout_too() -> None:
    """Hand-derived: a cube with a cube touching each of its four faces is not free."""
    c = 0.05
    mid = [0.4, 0.3, 0.0]
    walls = [[0.4 + c, 0.3, 0.0], [0.4 - c, 0.3, 0.0], [0.4, 0.3 + c, 0.0], [0.4, 0.3 - c, 0.0]]
    pos = np.array([mid, *walls])
    goal = pos + np.array([0.0, 0.0, 0.0])
    goal[0] = [0.1, 0.1, 0.0]
    scene = Scene(["cube"] * 5, [[c, c, c]] * 5, pos, goal, Table())
    target, free = LegalMoves(scene).targets(scene.pos)
    assert free.tolist() == [False, True, True, True, True]
    assert not target[0]
    # one wall a gripper's width away: free again
    pos[1, 0] += 0.031
    scene = Scene(["cube"] * 5, [[c, c, c]] * 5, pos, goal, Table())
    assert LegalMoves(scene).targets(scene.pos)[1][0]


def test_a_box_without_thickness_walls_nothing_in() -> None:
    """Hand-derived: a wall of zero height beside a cube's side overlaps none of its height.

    The overlap of two extents needs each extent itself to be longer than TOL; the
    rollout's pairwise differences alone would call this wall a neighbour.
    """
    c = 0.05
    pos = np.array(
        [[0.4, 0.3, 0.0], [0.4 + c, 0.3, 0.02], [0.4 - c, 0.3, 0.0], [0.4, 0.3 + c, 0.0], [0.4, 0.3 - c, 0.0]]
    )
    sizes = np.array([[c, c, c], [c, c, 0.0], [c, c, c], [c, c, c], [c, c, c]])
    goal = pos.copy()
    goal[0] = [0.1, 0.1, 0.0]
    scene = Scene(["cube"] * 5, sizes, pos, goal, Table())
    target, free = LegalMoves(scene).targets(scene.pos)
    assert free.tolist() == scene.free().tolist() == [True] * 5
    assert target.tolist() == [move_violation(scene, i, scene.goal[i]) is None for i in range(5)]
    assert target[0]


@settings(max_examples=examples(40), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=edge_states(), pick=st.integers(0, 10_000), to_goal=st.booleans())
def test_relations_after_a_move_are_those_of_the_state_it_leads_to(case, pick: int, to_goal: bool) -> None:
    """`LegalMoves.moved` works out only the moved object's pairs: it must give what a state's
    whole pairwise check gives, and the same answers as the reference, whether the move was
    legal or not (to the goal, or onto the pose of another object: touching, stacked, inside)."""
    types, state = case
    scene = Scene(types, state.sizes, state.pos, state.goal, Table())
    legal = LegalMoves(scene)
    node, other = pick % scene.n, (pick // scene.n) % scene.n
    after = scene.pos.copy()
    after[node] = scene.goal[node] if to_goal else scene.pos[other] + [0.0, 0.0, scene.sizes[other, 2]]
    relations = legal.moved(legal.relations(scene.pos), after, node)
    full = legal.relations(after)
    assert np.array_equal(relations.pairs, full.pairs) and np.array_equal(relations.numbers, full.numbers)
    assert np.array_equal(relations.counts, full.pairs.sum(axis=1))
    moved = Scene(types, state.sizes, after, state.goal, Table())
    candidates = legal.candidates_of(relations, after)
    assert candidates[:, 1].tolist() == moved.free().tolist()
    want = [
        move_violation(moved, i, moved.goal[i]) is None and not moved.at_goal()[i] for i in range(scene.n)
    ]
    assert candidates[:, 0].tolist() == want


@settings(max_examples=examples(30), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=edge_states(max_n=12), strategy=st.sampled_from(["staging", "nearest_free"]))
def test_a_pose_scan_given_the_legality_checks_terms_finds_the_same_pose(case, strategy: str) -> None:
    """`intermediate_pose(..., terms=LegalMoves.scan_terms(...))` skips working out the side
    cover: the terms must be `scene_terms`, and the pose it finds (or that none qualifies)
    what the scan alone finds."""
    types, state = case
    scene = Scene(types, state.sizes, state.pos, state.goal, Table())
    legal = LegalMoves(scene)
    relations = legal.relations(scene.pos)
    lo, hi = scene.corners()
    for i in range(scene.n):  # the scan's terms: `scene_terms`, from geometry.side_cover
        before, base = scene_terms(lo[None], hi[None], np.array([i]), scene.table.gripper_clearance)
        got = legal.scan_terms(relations, i)
        assert np.array_equal(got[0], before[0]) and np.array_equal(got[1], base[0])
    for i in np.flatnonzero(scene.free()):
        try:
            want = intermediate_pose(scene, int(i), strategy, 0.02)
        except NoIntermediatePose:
            want = None
        try:
            got = intermediate_pose(scene, int(i), strategy, 0.02, legal.scan_terms(relations, int(i)))
        except NoIntermediatePose:
            got = None
        assert (got is None and want is None) or np.array_equal(got, want)
