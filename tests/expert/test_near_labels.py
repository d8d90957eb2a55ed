"""The labels from nearby pairs equal the all-pairs labelling, on expert states and on
hypothetical ones (boxes pushed into and away from each other)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pantry.expert.batch import solve_batch
from pantry.expert.intermediate import scene_terms
from pantry.expert.labels import analyse_arrays
from pantry.expert.near_labels import analyse_near
from pantry.keys import TARGET
from pantry.world.geometry import box_corners
from pantry.world.sampling import draws_per_scene, sample_scenes, table_from_config
from pantry.world.scene import Table
from tests import reference as ref
from tests.conftest import examples, world_config
from tests.strategies import edge_states


def expert_states(seed: int, n: int, catalog: str, scenes: int = 4):
    cfg = world_config(catalog, "world=table_large").sized_for(n)
    rng = np.random.default_rng(seed)
    _, sizes, start, goal = sample_scenes(
        rng.random((scenes, draws_per_scene(n))), n, cfg, lambda s, k: rng.random(k)
    )
    table = table_from_config(cfg)
    episodes = solve_batch(sizes, start, goal, table)
    return sizes[episodes.scene], episodes.pos, goal[episodes.scene], table, rng


@settings(max_examples=examples(10), deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 40),
    catalog=st.sampled_from(["ycb", "cubes"]),
    jitter=st.sampled_from([0.0, 0.01, 0.05]),
)
def test_near_labels_equal_the_all_pairs_labels(seed: int, n: int, catalog: str, jitter: float) -> None:
    sizes, pos, goal, table, rng = expert_states(seed, n, catalog)
    if jitter:  # hypothetical states: a third of the boxes slid, some into others, some off their carriers
        moved = rng.random(pos.shape[:2] + (1,)) < 0.3
        pos = pos.copy()
        pos[..., :2] += np.round(rng.normal(0.0, jitter, pos[..., :2].shape), 3) * moved
    lo, hi = box_corners(pos, sizes)
    goal_lo, goal_hi = box_corners(goal, sizes)
    dense = analyse_arrays(pos, goal, lo, hi, goal_lo, goal_hi, table)
    for every_pair in (False, True):
        near = analyse_near(pos, goal, lo, hi, goal_lo, goal_hi, table, every_pair=every_pair)
        for name in ("labels", "open", "free", "blocks", "must_move"):
            np.testing.assert_array_equal(getattr(near, name), getattr(dense, name), err_msg=name)
    # the staging scan's terms for moving some object of each state
    node = rng.integers(0, n, len(pos))
    rows = np.flatnonzero(rng.random(len(pos)) < 0.5)
    before, base = near.scene_terms(rows, node[rows])
    want_before, want_base = scene_terms(lo[rows], hi[rows], node[rows], table.gripper_clearance)
    np.testing.assert_array_equal(before, want_before)
    np.testing.assert_array_equal(base, want_base)


def test_a_surrounded_object_is_surrounded_whoever_moves() -> None:
    """The far-pairs term: an open object hemmed in on all four sides stays hemmed in when an
    object far away goes to its goal, so that object's goal move `surrounds` it (no target)."""
    sizes = np.full((1, 6, 3), 0.05)
    # object 0 in the middle, 1-4 touching its four sides, 5 far away; 0 and 5 not at their goals
    pos = np.array(
        [[[0.3, 0.3, 0], [0.35, 0.3, 0], [0.25, 0.3, 0], [0.3, 0.35, 0], [0.3, 0.25, 0], [0.7, 0.5, 0]]]
    )
    goal = pos.copy()
    goal[0, 0] = [0.1, 0.5, 0]
    goal[0, 5] = [0.7, 0.1, 0]
    table = table_from_config(world_config())
    lo, hi = box_corners(pos, sizes)
    goal_lo, goal_hi = box_corners(goal, sizes)
    dense = analyse_arrays(pos, goal, lo, hi, goal_lo, goal_hi, table)
    assert dense.surrounds[0, 5, 0]  # moving 5 leaves 0 surrounded (it already is)
    near = analyse_near(pos, goal, lo, hi, goal_lo, goal_hi, table)
    np.testing.assert_array_equal(near.labels, dense.labels)
    assert near.surrounded[0, 0] and not near.free[0, 0]
    assert near.labels[0, 5] != TARGET  # its goal move leaves object 0 surrounded


@settings(max_examples=examples(100), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=edge_states())
def test_near_labels_agree_with_the_reference_on_edge_states(case) -> None:
    """Touching faces and gaps at the clearance +- a hair: where a pair search could drop a pair."""
    _, state = case
    sizes, pos, goal = (np.array(v, dtype=np.float64)[None] for v in (state.sizes, state.pos, state.goal))
    lo, hi = box_corners(pos, sizes)
    goal_lo, goal_hi = box_corners(goal, sizes)
    near = analyse_near(pos, goal, lo, hi, goal_lo, goal_hi, Table())
    want = ref.analyse(state)
    assert near.labels[0].tolist() == want.labels
    assert near.free[0].tolist() == want.free
    assert near.blocks[0].tolist() == want.blocks
    assert near.must_move[0].tolist() == want.must_move
