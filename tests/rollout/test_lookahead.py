"""The lookahead planner and the expert's move order: hand-built scenes where a greedy policy
wastes moves, the A* optimum on tiny scenes, and no illegal move or longer plan ever."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantry.expert import NoIntermediatePose, analyse, solve
from pantry.expert.optimal import optimal_length
from pantry.keys import INTERMEDIATE, N_CLASSES, TARGET
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.lookahead import LookaheadPolicy
from pantry.rollout.policies import ordered_moves, ranked_moves
from pantry.rollout.policy_choice import make_policy
from pantry.world import Scene, Table, apply_move, sample_scene
from tests.conftest import world_config

GRID = 0.02
CUBE = [0.05, 0.05, 0.05]


class FixedScorer:
    """A stand-in for ModelScorer: the same (n, C) probabilities in every state."""

    def __init__(self, probs: np.ndarray) -> None:
        self.probs = np.asarray(probs, dtype=np.float32)

    def reset(self, scene: Scene) -> None:
        pass

    def probabilities(self, pos: np.ndarray) -> np.ndarray:
        return self.probs.copy()


class OracleScorer:
    """The expert's labels of each state as (almost) certain probabilities: a perfect model."""

    def reset(self, scene: Scene) -> None:
        self.scene = scene

    def probabilities(self, pos: np.ndarray) -> np.ndarray:
        s = self.scene
        labels = analyse(Scene(s.object_types, s.sizes, pos, s.goal, s.table)).labels
        probs = np.full((s.n, N_CLASSES), 0.01, dtype=np.float32)
        probs[np.arange(s.n), labels] = 0.98
        return probs


class RandomScorer:
    """Random probabilities, a function of the state (as a model's are): any ranking a model could give."""

    def __init__(self, seed: int) -> None:
        self.seed = seed

    def reset(self, scene: Scene) -> None:
        pass

    def probabilities(self, pos: np.ndarray) -> np.ndarray:
        state = zlib.crc32(np.round(pos, 6).tobytes())
        p = np.random.default_rng([self.seed, state]).random((len(pos), N_CLASSES)).astype(np.float32)
        return p / p.sum(axis=1, keepdims=True)


def play(policy, scene: Scene, budget: int) -> tuple[bool, list[tuple[int, int]]]:
    """Run `policy` on `scene` as the runner does; every move passes `apply_move` (it raises)."""
    try:
        plan = solve(scene, "staging", GRID)
    except NoIntermediatePose:
        plan = []
    expert = ExpertCache("staging", GRID, plan)
    policy.reset(scene, np.random.default_rng(0))
    state, moves = scene.copy(), []
    while not state.solved() and len(moves) < budget:
        decision = policy.decide(state, expert)
        if decision is None:
            break
        assert decision.legal
        state = apply_move(state, decision.node, decision.dest)
        moves.append((decision.node, decision.kind))
    return state.solved(), moves


def two_free_cubes() -> Scene:
    """Two cubes on the floor, each goal free a few centimetres away: two moves solve it."""
    pos = [[0.10, 0.10, 0.0], [0.30, 0.10, 0.0]]
    goal = [[0.10, 0.40, 0.0], [0.30, 0.40, 0.0]]
    return Scene(["cube"] * 2, [CUBE] * 2, pos, goal, Table())


# A model that would rather park than place: parking probability 0.8 (object 0 a little more),
# target 0.15, below `ordered`'s threshold, so no rule puts the target moves first.
PARKER = [[0.15, 0.04, 0.81], [0.15, 0.05, 0.80]]


def test_ordered_puts_target_moves_first_only_above_the_threshold() -> None:
    probs = np.array([[0.3, 0.1, 0.6], [0.1, 0.1, 0.8], [0.5, 0.4, 0.1]], dtype=np.float32)
    legal = np.ones((3, 2), dtype=bool)
    # flat index = node * 2 + column (0 target, 1 intermediate)
    assert ranked_moves(probs, legal).tolist() == [3, 1, 4, 0, 2, 5]
    assert ordered_moves(probs, legal).tolist() == [4, 0, 3, 1, 2, 5]  # targets at 0.5 and 0.3 go first


def test_lookahead_finds_the_two_move_plan_where_greedy_parks_both() -> None:
    scene = two_free_cubes()
    ok, greedy = play(make_policy("verified", FixedScorer(PARKER)), scene, budget=6)
    assert ok and [kind for _, kind in greedy] == [INTERMEDIATE, INTERMEDIATE, TARGET, TARGET]
    ok, moves = play(LookaheadPolicy(FixedScorer(PARKER)), scene, budget=6)
    assert ok and moves == [(0, TARGET), (1, TARGET)]  # both straight to their goals
    assert optimal_length(scene, GRID) == 2


def test_the_masked_policy_loops_where_lookahead_solves() -> None:
    scene = two_free_cubes()
    ok, moves = play(make_policy("masked", FixedScorer(PARKER)), scene, budget=6)
    assert not ok and moves == [(0, INTERMEDIATE)] * 6  # parks object 0 again and again
    assert play(LookaheadPolicy(FixedScorer(PARKER)), scene, budget=6)[0]


def _scenes(n: int, count: int, seed: int):
    world = world_config()
    for k in range(count):
        scene = sample_scene(np.random.default_rng([seed, n, k]), n, world)
        try:
            yield scene, solve(scene, "staging", GRID)
        except NoIntermediatePose:
            continue


@pytest.mark.parametrize("n", [2, 3])
def test_a_wide_lookahead_with_a_perfect_model_is_optimal_on_tiny_scenes(n: int) -> None:
    """Every move judged (width 2n), the expert's labels as the model: the A* plan length."""
    checked = 0
    for scene, _ in _scenes(n, 12, seed=7):
        optimal = optimal_length(scene, GRID)
        ok, moves = play(LookaheadPolicy(OracleScorer(), width=2 * n), scene, budget=3 * n)
        assert ok and len(moves) == optimal
        checked += 1
    assert checked >= 8


@settings(max_examples=12, deadline=None)
@given(n=st.integers(2, 6), k=st.integers(0, 10_000), seed=st.integers(0, 2**16))
def test_lookahead_never_moves_illegally_nor_takes_longer_than_its_base(n: int, k: int, seed: int) -> None:
    """Any ranking: every move is legal (`play` applies it), and with continuations played to
    the end (horizon = the step budget) the plan is never longer than the verified rule's in
    the same order (width 1, the base policy)."""
    scene = sample_scene(np.random.default_rng([seed, k]), n, world_config())
    base_ok, base = play(LookaheadPolicy(RandomScorer(seed), width=1), scene, budget=3 * n)
    ok, moves = play(LookaheadPolicy(RandomScorer(seed), horizon=3 * n), scene, budget=3 * n)
    if base_ok:
        assert ok and len(moves) <= len(base)


def test_a_lookahead_rollout_is_legal_and_reproducible(trained_run, tmp_path) -> None:
    """`pantry rollout policy=lookahead`: no illegal move, and the same config gives the same bytes."""
    from pantry import keys
    from pantry.rollout.runner import rollout
    from tests.rollout.conftest import rollout_config

    outs = []
    for name in ("a", "b"):
        cfg = rollout_config(
            f"run={trained_run}", "policy=lookahead", "n_objects=5", "episodes=3", f"out={tmp_path / name}",
            "log_start=0",
        )  # fmt: skip
        metrics = rollout(cfg).metrics
        assert metrics["illegal_move_rate"] == 0.0 and metrics["outcomes"]["illegal_move"] == 0
        outs.append(tmp_path / name)
    assert (outs[0] / keys.EPISODES_FILE).read_bytes() == (outs[1] / keys.EPISODES_FILE).read_bytes()
