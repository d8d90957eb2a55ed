"""The policies' building blocks: vectorised legality, the model's choice, the masked fallback."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pantry.expert import NoIntermediatePose, intermediate_pose
from pantry.keys import INTERMEDIATE, LEAVE, TARGET
from pantry.model import GNN
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.legal import LegalMoves
from pantry.rollout.policies import ModelScorer, RandomPolicy, best_move, first_feasible, ranked_moves
from pantry.world import apply_move, move_violation, sample_scene
from tests.conftest import world_config


def _check_state(scene, legal: LegalMoves) -> np.ndarray:
    target, free = legal.targets(scene.pos)
    expected = [move_violation(scene, i, scene.goal[i]) is None for i in range(scene.n)]
    assert target.tolist() == expected
    assert free.tolist() == scene.free().tolist()
    for i in range(scene.n):  # one subject at a time, as the model policy asks
        one, one_free = legal.targets(scene.pos, np.array([i]))
        assert (bool(one[0]), bool(one_free[0])) == (expected[i], bool(free[i]))
    candidates = legal.candidates(scene.pos)
    assert candidates[:, 0].tolist() == (target & ~scene.at_goal()).tolist()
    assert candidates[:, 1].tolist() == free.tolist()
    return candidates


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 15), moves=st.integers(0, 10))
def test_legal_moves_agree_with_move_violation_on_random_play(seed: int, n: int, moves: int) -> None:
    """Random legal play (goal moves and parking) visits stacks, staging and blocked objects alike."""
    rng = np.random.default_rng(seed)
    scene = sample_scene(rng, n, world_config())
    legal = LegalMoves(scene)
    for _ in range(moves):
        flat = np.flatnonzero(_check_state(scene, legal))
        if not len(flat):
            break
        node, column = divmod(int(rng.choice(flat)), 2)
        if column == 0:
            scene = apply_move(scene, node, scene.goal[node])
            continue
        try:
            scene = apply_move(scene, node, intermediate_pose(scene, node, "staging", 0.02))
        except NoIntermediatePose:
            continue
    _check_state(scene, legal)


def test_model_choice_ignores_leave_and_breaks_ties_by_node() -> None:
    probs = np.array([[0.1, 0.8, 0.1], [0.3, 0.3, 0.4], [0.4, 0.2, 0.4]])
    assert best_move(probs) == (1, INTERMEDIATE)  # ties (0.4) go to the lowest node
    probs[2, TARGET] = 0.45
    assert best_move(probs) == (2, TARGET)
    probs = np.array([[0.0, 1.0, 0.0], [0.2, 0.7, 0.1]])  # leave is never a move, however likely
    assert probs.argmax(axis=1).tolist() == [LEAVE, LEAVE] and best_move(probs) == (1, TARGET)


def test_masked_ranking_keeps_only_candidates_best_first() -> None:
    probs = np.array([[0.7, 0.1, 0.2], [0.1, 0.3, 0.6], [0.05, 0.9, 0.05]])
    candidates = np.array([[False, True], [True, True], [False, False]])
    order = ranked_moves(probs, candidates)
    assert order.tolist() == [3, 1, 2]  # node 1 parking (0.6), node 0 parking (0.2), node 1 target (0.1)


class _NoPoseFor(ExpertCache):
    """An expert cache that finds no intermediate pose for some objects."""

    def __init__(self, blocked: set[int]) -> None:
        super().__init__("staging", 0.01)
        self.blocked = blocked

    def intermediate(self, scene, node):
        return None if node in self.blocked else super().intermediate(scene, node)


def test_masked_falls_back_when_the_best_parking_has_no_pose() -> None:
    scene = sample_scene(np.random.default_rng(4), 5, world_config())
    free = np.flatnonzero(scene.free())
    assert len(free) >= 2
    first, second = (int(i) for i in free[:2])
    order = np.array([first * 2 + 1, second * 2 + 1])  # park `first`, else park `second`
    decision = first_feasible(scene, _NoPoseFor({first}), order, None)
    assert (decision.node, decision.kind, decision.legal) == (second, INTERMEDIATE, True)
    assert move_violation(scene, second, decision.dest) is None
    assert first_feasible(scene, _NoPoseFor({first, second}), order, None) is None


def test_random_policy_is_uniform_over_feasible_moves() -> None:
    scene = sample_scene(np.random.default_rng(11), 6, world_config())
    policy = RandomPolicy()
    policy.reset(scene, np.random.default_rng(0))
    expert = ExpertCache("staging", 0.01)
    picks = [(d.node, d.kind) for d in (policy.decide(scene, expert) for _ in range(600))]
    feasible = {
        (int(f) // 2, (TARGET, INTERMEDIATE)[int(f) % 2])
        for f in np.flatnonzero(policy.legal.candidates(scene.pos))
        if int(f) % 2 == 0 or expert.intermediate(scene, int(f) // 2) is not None
    }
    assert set(picks) == feasible
    counts = np.array([picks.count(m) for m in sorted(feasible)])
    assert counts.min() > 0.5 * 600 / len(feasible)  # roughly flat (each > half its fair share)


def test_the_scorers_probabilities_are_the_networks_softmax_and_rank_moves_alike() -> None:
    """The planner's numpy step against torch's softmax of `forward` on the same float32 features."""
    torch.manual_seed(0)
    gnn = GNN().eval()
    scorer = ModelScorer(gnn, include_sizes=False)
    rng = np.random.default_rng(7)
    for _ in range(10):
        scene = sample_scene(rng, 15, world_config())
        scorer.reset(scene)
        ours = scorer.probabilities(scene.pos)
        x = torch.from_numpy(np.concatenate([scene.pos, scene.goal], axis=1).astype(np.float32))
        with torch.inference_mode():
            theirs = torch.softmax(gnn(x, torch.zeros(15, dtype=torch.int64), 1), dim=1).numpy()
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-6)
        candidates = LegalMoves(scene).candidates(scene.pos)
        assert ranked_moves(ours, candidates).tolist() == ranked_moves(theirs, candidates).tolist()
