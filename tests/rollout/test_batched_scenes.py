"""The rollout's scenes sampled, solved and labelled side by side, against one at a time."""

from __future__ import annotations

import numpy as np
import pytest

from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.legal import LegalMoves
from pantry.rollout.runner import SceneMemo, solve_scene, solve_scenes
from pantry.world import apply_move, sample_scene, sampling
from pantry.world.sampling import sample_scenes_seeded
from tests.conftest import world_config
from tests.reference import expert as ref
from tests.rollout.conftest import rollout_config


def _same_scene(a, b) -> None:
    assert a.object_types == b.object_types and a.table == b.table
    for name in ("sizes", "pos", "goal"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


@pytest.mark.parametrize("rule", [(0.0, False), (0.01, True)])  # the plain world's, the simulator's
@pytest.mark.parametrize("tries", [sampling.TRIES_DRAWN, 1])  # 1: most objects need more numbers
def test_scenes_sampled_side_by_side_are_those_sampled_alone(rule, tries, monkeypatch) -> None:
    monkeypatch.setattr(sampling, "TRIES_DRAWN", tries)
    world = world_config("ycb")
    seeds = [[7, k] for k in range(12)]
    together = sample_scenes_seeded(seeds, 15, world, *rule)
    for seed, scene in zip(seeds, together, strict=True):
        _same_scene(scene, sample_scene(np.random.default_rng(seed), 15, world, *rule))
    assert sample_scenes_seeded([], 15, world) == []


def test_scenes_solved_side_by_side_are_solved_as_alone() -> None:
    # a shallow staging strip: some scenes have no intermediate pose and are skipped
    cfg = rollout_config("policy=expert", "n_objects=12", "episodes=5", "world.staging_depth=0.12")
    together = solve_scenes(cfg, range(3, 33))
    skipped = 0
    for k, solved in zip(range(3, 33), together, strict=True):
        alone = solve_scene(cfg, k)
        _same_scene(solved.scene, alone.scene)
        if alone.solution is None:
            assert solved.solution is None and solved.expert is None
            skipped += 1
            continue
        assert len(solved.solution) == len(alone.solution)
        for got, want in zip(solved.solution, alone.solution, strict=True):
            assert np.array_equal(got.pos, want.pos) and np.array_equal(got.labels, want.labels)
            assert (got.move.node, got.move.kind) == (want.move.node, want.move.kind)
            assert np.array_equal(got.move.dest, want.move.dest)
    assert 0 < skipped < 30


def test_a_filled_memo_holds_enough_solvable_scenes_in_order() -> None:
    cfg = rollout_config("policy=expert", "n_objects=12", "episodes=6", "world.staging_depth=0.12")
    memo = SceneMemo().fill(cfg)
    ks = sorted(key[-1] for key in memo._solved)
    assert ks == list(range(len(ks)))
    solvable = [k for k in ks if memo.get(cfg, k).solution is not None]
    assert len(solvable) >= 6 and solvable[5] == max(solvable)  # no scene drawn beyond the sixth's


def test_labels_of_many_states_are_the_reference_labels_of_each() -> None:
    """The states of a random walk, labelled in one batch, against the reference labeller."""
    cfg = rollout_config("policy=expert", "n_objects=9", "episodes=1")
    scene = solve_scene(cfg, 0).scene
    rng = np.random.default_rng(3)
    legal, states, state = LegalMoves(scene), [], scene
    for _ in range(25):
        states.append(state)
        moves = np.flatnonzero(legal.candidates(state.pos)[:, 0])  # legal moves to a goal
        if not len(moves):
            break
        node = int(rng.choice(moves))
        state = apply_move(state, node, scene.goal[node])
    states += states[:3]  # repeated states: labelled once, answered each time
    cache = ExpertCache(cfg.expert.intermediate, cfg.expert.grid_step)
    got = cache.labels_of(scene, [s.pos for s in states])
    assert len(got) == len(states) > 5
    for s, labels in zip(states, got, strict=True):
        want = ref.analyse(ref.RefState.of(s.sizes, s.pos, s.goal)).labels
        assert labels.tolist() == want and labels.dtype == np.int8
    assert cache.labels_of(scene, []) == []
