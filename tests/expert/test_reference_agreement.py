"""pantry's labeller and expert agree with the independent reference on generated states.

Two sources of states: `edge_states` (arbitrary valid states whose boxes touch,
nearly touch, sit at the clearance's edge and stack; both catalogs, n 1..20), and
the states of pantry's own expert episodes from sampled scenes, where every move
(intermediate destinations of both strategies included) is checked too.
More examples run under --runslow (see tests/conftest.py: `examples`).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pantry.expert import NoIntermediatePose, analyse, choose_node, expert_move, solve
from pantry.keys import INTERMEDIATE
from pantry.world import Scene, Table, apply_move, sample_scene
from tests import reference as ref
from tests.conftest import examples, world_config
from tests.strategies import edge_states

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def pantry_scene(types: list[str], state: ref.RefState) -> Scene:
    return Scene(types, state.sizes, state.pos, state.goal, Table())


def assert_analysis_agrees(scene: Scene, state: ref.RefState) -> ref.RefAnalysis:
    """Every fact of pantry's analysis equals the reference's, object by object."""
    got, want = analyse(scene), ref.analyse(state)
    assert got.open.tolist() == want.open
    assert got.free.tolist() == want.free
    for k in np.flatnonzero(got.open):
        assert set(np.flatnonzero(got.surrounds[k]).tolist()) == want.surrounds[k], f"surrounds({k})"
    assert got.blocks.tolist() == want.blocks
    assert got.must_move.tolist() == want.must_move
    assert got.labels.tolist() == want.labels
    return want


def assert_move_agrees(scene: Scene, state: ref.RefState, labels: list[int], strategy: str) -> None:
    """Same node, kind and destination (or both find no intermediate pose)."""
    try:
        want = ref.expert_move(state, labels, strategy)
    except ref.RefNoIntermediatePose:
        with pytest.raises(NoIntermediatePose):
            expert_move(scene, np.array(labels, dtype=np.int8), strategy)
        return
    got = expert_move(scene, np.array(labels, dtype=np.int8), strategy)
    assert (got.node, got.kind) == (want.node, want.kind)
    np.testing.assert_allclose(got.dest, want.dest, rtol=0, atol=1e-12)


@settings(max_examples=examples(150), **SETTINGS)
@given(case=edge_states())
def test_labels_agree_on_edge_states(case) -> None:
    types, state = case
    scene = pantry_scene(types, state)
    want = assert_analysis_agrees(scene, state)
    try:
        node_kind = ref.choose(state, want.labels)
    except ref.RefExpertStuck:
        with pytest.raises(RuntimeError):
            choose_node(scene, np.array(want.labels, dtype=np.int8))
        return
    assert choose_node(scene, np.array(want.labels, dtype=np.int8)) == node_kind


@settings(max_examples=examples(40), **SETTINGS)
@given(case=edge_states(max_n=12), strategy=st.sampled_from(["staging", "nearest_free"]))
def test_intermediate_poses_agree_on_edge_states(case, strategy: str) -> None:
    types, state = case
    scene = pantry_scene(types, state)
    labels = ref.analyse(state).labels
    for node in [i for i, label in enumerate(labels) if label == INTERMEDIATE][:2]:
        only = [INTERMEDIATE if i == node else ref.LEAVE for i in range(state.n)]
        assert_move_agrees(scene, state, only, strategy)


@settings(max_examples=examples(25), **SETTINGS)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 20),
    catalog=st.sampled_from(["ycb", "cubes"]),
    strategy=st.sampled_from(["staging", "nearest_free"]),
)
def test_expert_episodes_agree_state_by_state(seed: int, n: int, catalog: str, strategy: str) -> None:
    """Every state of pantry's episodes: same analysis, same move, same destination, until solved
    (or until both find no intermediate pose)."""
    scene = sample_scene(np.random.default_rng(seed), n, world_config(catalog))
    for _ in range(2 * n):
        if scene.solved():
            break
        state = ref.RefState.of(scene.sizes, scene.pos, scene.goal)
        labels = assert_analysis_agrees(scene, state).labels
        assert_move_agrees(scene, state, labels, strategy)
        try:
            move = expert_move(scene, np.array(labels, dtype=np.int8), strategy)
        except NoIntermediatePose:
            return
        scene = apply_move(scene, move.node, move.dest)
    assert scene.solved()


def test_episode_solutions_agree_with_reference_solve() -> None:
    """pantry's `solve` and the reference's give the same moves on a few seeded scenes."""
    for seed in range(4):
        scene = sample_scene(np.random.default_rng(seed), 6, world_config())
        got = solve(scene, "nearest_free")
        want = ref.solve(ref.RefState.of(scene.sizes, scene.pos, scene.goal), "nearest_free")
        assert [(s.move.node, s.move.kind) for s in got] == [(s.move.node, s.move.kind) for s in want]
        for a, b in zip(got, want):
            assert a.labels.tolist() == b.labels
            np.testing.assert_allclose(a.move.dest, b.move.dest, rtol=0, atol=1e-12)
