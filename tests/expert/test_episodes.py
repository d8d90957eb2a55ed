"""Expert episodes: always solved within 2n legal moves that obey the intermediate rules."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pantry.expert import NoIntermediatePose, solve
from pantry.keys import INTERMEDIATE, TARGET
from pantry.world import apply_move, move_violation, sample_scene
from pantry.world.geometry import TOL, box_corners, footprint_gap
from tests import reference as ref
from tests.conftest import examples, world_config


def check_episode(scene, strategy: str) -> None:
    steps = solve(scene, strategy)
    n = scene.n
    assert len(steps) <= 2 * n
    moves_per_object = np.zeros(n, dtype=int)
    state = scene.copy()
    for step in steps:
        np.testing.assert_array_equal(step.pos, state.pos)
        # the labels the episode recorded are the independent reference's labels of this state
        assert ref.analyse(ref.RefState.of(state.sizes, state.pos, state.goal)).labels == step.labels.tolist()
        # every target label is a move the world accepts right now
        for i in np.flatnonzero(step.labels == TARGET):
            assert move_violation(state, int(i), state.goal[i]) is None
        move = step.move
        assert step.labels[move.node] == move.kind
        surrounded_before = state.surrounded()
        after = apply_move(state, move.node, move.dest)  # raises if illegal
        changed = np.flatnonzero(np.any(after.pos != state.pos, axis=1))
        assert changed.tolist() == [move.node]
        if move.kind == TARGET:
            np.testing.assert_array_equal(move.dest, scene.goal[move.node])
        else:
            assert move.kind == INTERMEDIATE and move.dest[2] == 0.0
            assert not np.any(after.surrounded() & ~surrounded_before)
            lo, hi = box_corners(move.dest, scene.sizes[move.node])
            open_after = ~after.at_goal()
            goal_lo, goal_hi = after.goal_corners()
            gaps = footprint_gap(lo, hi, goal_lo[open_after], goal_hi[open_after])
            assert np.all(gaps >= scene.table.gripper_clearance - TOL)
        # objects not at their goal are never surrounded
        assert not np.any(after.surrounded() & ~after.at_goal())
        moves_per_object[move.node] += 1
        state = after
    assert state.solved()
    assert moves_per_object.max(initial=0) <= 2


@settings(max_examples=examples(25), deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 20),
    catalog=st.sampled_from(["ycb", "cubes"]),
    strategy=st.sampled_from(["staging", "nearest_free"]),
)
def test_expert_episodes_are_solved_by_legal_moves(seed: int, n: int, catalog: str, strategy: str) -> None:
    scene = sample_scene(np.random.default_rng(seed), n, world_config(catalog))
    try:
        check_episode(scene, strategy)
    except NoIntermediatePose:
        assert n >= 12  # only dense tables run out of parking space


def test_many_small_episodes() -> None:
    cfg = world_config()
    rng = np.random.default_rng(123)
    for _ in range(30):
        check_episode(sample_scene(rng, 5, cfg), "staging")


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 15))
def test_batch_predicates_match_their_one_at_a_time_definitions(seed: int, n: int) -> None:
    """The vectorised goal-move legality and `surrounds` equal the definitions applied per object."""
    from pantry.expert.labels import surrounds_matrix
    from pantry.world.geometry import surrounded
    from pantry.world.transition import goal_moves_legal

    scene = sample_scene(np.random.default_rng(seed), n, world_config())
    try:
        states = [step.pos for step in solve(scene)]
    except NoIntermediatePose:
        return
    for pos in states:
        state = scene.copy()
        state.pos = pos
        legal, free, _ = goal_moves_legal(state)
        assert free.tolist() == state.free().tolist()
        assert legal.tolist() == [move_violation(state, i, state.goal[i]) is None for i in range(n)]
        lo, hi = state.corners()
        goal_lo, goal_hi = state.goal_corners()
        fast = surrounds_matrix(lo, hi, goal_lo, goal_hi, state.table.gripper_clearance)
        for k in range(n):
            lo_k, hi_k = lo.copy(), hi.copy()
            lo_k[k], hi_k[k] = goal_lo[k], goal_hi[k]
            slow = surrounded(lo_k, hi_k, state.table.gripper_clearance)
            slow[k] = False
            assert fast[k].tolist() == slow.tolist()
