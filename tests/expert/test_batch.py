"""Solving and sampling many scenes at once gives each scene what it gets alone."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pantry.expert import NoIntermediatePose, solve
from pantry.expert.batch import solve_batch
from pantry.world import Scene
from pantry.world.sampling import draws_per_scene, sample_scenes, table_from_config
from tests.conftest import examples, world_config


@settings(max_examples=examples(8), deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12), catalog=st.sampled_from(["ycb", "cubes"]))
def test_a_batch_solves_each_scene_as_it_is_solved_alone(seed: int, n: int, catalog: str) -> None:
    cfg = world_config(catalog)
    rng = np.random.default_rng(seed)
    batch = 6
    codes, sizes, start, goal = sample_scenes(
        rng.random((batch, draws_per_scene(n))), n, cfg, lambda s, k: rng.random(k)
    )
    table = table_from_config(cfg)
    # checked: every move the batch makes is held to the world's move_violation
    together = solve_batch(sizes, start, goal, table, checked=True)
    for s in range(batch):
        rows = together.scene == s
        try:
            alone = solve(Scene([""] * n, sizes[s], start[s], goal[s], table), checked=True)
        except NoIntermediatePose:
            assert together.dropped[s] and not rows.any()
            continue
        assert together.lengths[s] == len(alone) == rows.sum()
        assert together.step[rows].tolist() == list(range(len(alone)))
        for k, step in zip(np.flatnonzero(rows), alone):
            np.testing.assert_array_equal(together.pos[k], step.pos)
            assert together.labels[k].tolist() == step.labels.tolist()
            assert (together.node[k], together.kind[k]) == (step.move.node, step.move.kind)
            np.testing.assert_array_equal(together.dest[k], step.move.dest)


def test_a_scene_depends_only_on_its_own_numbers() -> None:
    """The same row of numbers gives the same scene, whatever else is in the batch."""
    cfg = world_config()
    n = 6
    rng = np.random.default_rng(3)
    uniforms = rng.random((5, draws_per_scene(n)))
    spare = [np.random.default_rng([9, s]) for s in range(5)]
    many = sample_scenes(uniforms, n, cfg, lambda s, k: spare[s].random(k))
    for s in range(5):
        again = np.random.default_rng([9, s])
        one = sample_scenes(uniforms[s : s + 1], n, cfg, lambda _, k, g=again: g.random(k))
        for got, want in zip(many, one):
            np.testing.assert_array_equal(got[s], want[0])
