"""The verified planner: every move passes the transition function, no state comes back,
and greedy loops that trap the masked policy end."""

from __future__ import annotations

import numpy as np
import torch

from pantry.expert import NoIntermediatePose, solve
from pantry.keys import INTERMEDIATE
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.policies import ModelScorer
from pantry.rollout.policy_choice import make_policy
from pantry.world import apply_move, sample_scene
from tests.conftest import world_config


class Parker(torch.nn.Module):
    """A stubborn 'model': every object should be parked, object 0 most of all (greedy loops)."""

    def forward(self, x, batch, n_graphs):
        logits = torch.zeros(x.shape[0], 3)
        logits[:, INTERMEDIATE] = 1.0 - 0.1 * torch.arange(x.shape[0])
        logits[:, 0] = 0.5  # target below any parking
        return logits


def _episode(policy, scene, budget: int) -> tuple[bool, list[bytes], list[tuple[int, int]]]:
    expert = ExpertCache("staging", 0.02, solve(scene, "staging", 0.02))
    policy.reset(scene, np.random.default_rng(0))
    state, keys, moves = scene.copy(), [scene.pos.round(6).tobytes()], []
    for _ in range(budget):
        if state.solved():
            return True, keys, moves
        decision = policy.decide(state, expert)
        if decision is None:
            break
        state = apply_move(state, decision.node, decision.dest)  # raises if the world refuses it
        keys.append(state.pos.round(6).tobytes())
        moves.append((decision.node, decision.kind))
    return state.solved(), keys, moves


def test_verified_never_revisits_a_state_and_ends_greedy_loops() -> None:
    world = world_config()
    solved = {"masked": 0, "verified": 0}
    episodes = 0
    for k in range(12):
        scene = sample_scene(np.random.default_rng([3, k]), 5, world)
        try:
            solve(scene, "staging", 0.02)
        except NoIntermediatePose:
            continue
        episodes += 1
        for name in solved:
            policy = make_policy(name, ModelScorer(Parker(), include_sizes=False))
            ok, keys, moves = _episode(policy, scene, budget=3 * scene.n)
            solved[name] += ok
            if name == "verified":
                assert len(set(keys)) == len(keys)  # no state twice
                parked = [node for node, kind in moves if kind == INTERMEDIATE]
                assert len(parked) == len(set(parked))  # nobody parked twice
                assert len(moves) <= 2 * scene.n
    assert episodes >= 8
    assert solved["verified"] == episodes  # every object moves at most twice, and it solves all
    assert solved["masked"] < episodes  # the greedy policy loops on the same ranking
