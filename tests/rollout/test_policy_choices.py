"""The masked policy follows the model's ranking (not the expert), and the rollout's
label-agreement figure counts matches, checked with scripted scorers and the reference."""

from __future__ import annotations

import numpy as np
import pytest

from pantry.keys import INTERMEDIATE, LEAVE, TARGET
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.outputs import metrics
from pantry.rollout.policies import Decision, MaskedPolicy, Policy
from pantry.rollout.runner import run_episode
from pantry.world import Scene, Table, sample_scene
from tests import reference as ref
from tests.rollout.conftest import rollout_config

C = 0.05


class ScriptedScorer:
    """Fixed class probabilities, whatever the state."""

    def __init__(self, probs) -> None:
        self.probs = np.asarray(probs, dtype=np.float32)

    def reset(self, scene: Scene) -> None:
        pass

    def probabilities(self, pos: np.ndarray) -> np.ndarray:
        return self.probs


def three_cubes() -> Scene:
    # 0 and 1 free with legal goal moves; 2 carries cube 3, so it cannot move now.
    pos = [[0.1, 0.1, 0], [0.3, 0.1, 0], [0.5, 0.1, 0], [0.5, 0.1, C]]
    goal = [[0.1, 0.4, 0], [0.3, 0.4, 0], [0.5, 0.4, 0], [0.7, 0.4, 0]]
    return Scene(["cube"] * 4, [[C, C, C]] * 4, pos, goal, Table())


def masked_decision(scene: Scene, probs) -> Decision:
    policy = MaskedPolicy(ScriptedScorer(probs))
    policy.reset(scene, np.random.default_rng(0))
    return policy.decide(scene, ExpertCache("staging", 0.01))


def test_masked_takes_the_models_best_legal_move_not_the_experts() -> None:
    scene = three_cubes()
    state = ref.RefState.of(scene.sizes, scene.pos, scene.goal)
    assert ref.choose(state, ref.analyse(state).labels) == (0, TARGET)  # what the expert would do
    d = masked_decision(scene, [[0.1, 0.8, 0.1], [0.7, 0.2, 0.1], [0.1, 0.8, 0.1], [0.2, 0.7, 0.1]])
    assert (d.node, d.kind, d.legal) == (1, TARGET, True)
    np.testing.assert_array_equal(d.dest, scene.goal[1])


def test_masked_skips_illegal_moves_down_the_models_ranking() -> None:
    scene = three_cubes()
    # best: 2 to its goal (illegal: 3 rests on it); next: park 1; the expert would move 0
    probs = [[0.1, 0.85, 0.05], [0.1, 0.3, 0.6], [0.9, 0.05, 0.05], [0.05, 0.9, 0.05]]
    d = masked_decision(scene, probs)
    assert (d.node, d.kind, d.legal) == (1, INTERMEDIATE, True)
    assert ref.move_problem(ref.RefState.of(scene.sizes, scene.pos, scene.goal), 1, tuple(d.dest)) is None


class ReferencePlayer(Policy):
    """Plays the reference expert's moves; reports the reference labels shifted by `shift` as probs."""

    name = "model"
    uses_model = True

    def __init__(self, shift: int) -> None:
        self.shift = shift

    def decide(self, scene: Scene, expert) -> Decision:
        state = ref.RefState.of(scene.sizes, scene.pos, scene.goal)
        labels = np.array(ref.analyse(state).labels)
        probs = np.eye(3, dtype=np.float32)[(labels + self.shift) % 3]
        move = ref.expert_move(state, labels.tolist())
        return Decision(move.node, move.kind, np.array(move.dest), True, probs)


@pytest.mark.parametrize(("shift", "expected"), [(0, 1.0), (1, 0.0), (2, 0.0)])
def test_label_agreement_counts_matching_labels(shift: int, expected: float) -> None:
    cfg = rollout_config("policy=expert", "n_objects=4", "episodes=2")
    results = []
    for k in range(2):
        scene = sample_scene(np.random.default_rng([11, k]), 4, cfg.world)
        solution = ref.solve(ref.RefState.of(scene.sizes, scene.pos, scene.goal))
        result = run_episode(k, scene, [], ReferencePlayer(shift), cfg, np.random.default_rng(0), None)
        assert result.success and result.steps == len(solution)
        assert result.nodes_scored == 4 * len(solution)
        results.append(result)
    assert metrics(results, cfg, 0)["label_accuracy"] == expected


def test_label_agreement_of_a_half_right_model() -> None:
    """Hand-derived: a model that always says `leave` agrees on exactly the leave labels."""
    cfg = rollout_config("policy=expert", "n_objects=4", "episodes=1")
    scene = sample_scene(np.random.default_rng([12, 0]), 4, cfg.world)

    class AlwaysLeave(ReferencePlayer):
        def decide(self, scene, expert):
            d = super().decide(scene, expert)
            d.probs = np.tile(np.float32([0.1, 0.8, 0.1]), (scene.n, 1))
            return d

    result = run_episode(0, scene, [], AlwaysLeave(0), cfg, np.random.default_rng(0), None)
    steps = ref.solve(ref.RefState.of(scene.sizes, scene.pos, scene.goal))
    leaves = sum(step.labels.count(LEAVE) for step in steps)
    assert (result.nodes_agreed, result.nodes_scored) == (leaves, 4 * len(steps))
    assert metrics([result], cfg, 0)["label_accuracy"] == pytest.approx(leaves / (4 * len(steps)))
