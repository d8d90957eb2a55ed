"""The lookahead planner makes the very moves of its plain definition, written out here.

`Reference` is the rollout algorithm of `pantry.rollout.lookahead` in its simplest form:
one state at a time, the world's own checks (`move_violation`, `Scene.free`) for which
moves exist, `intermediate_pose` for where a parking goes, every candidate's pose worked
out before the order is cut, each continuation played to its end. It shares no code with
the planner but the model's order (`ordered_moves`, tested on its own), so the planner's
batching, caching and pruning must leave every decision of every episode as it is:
same object, same kind, same destination, and None at the same state.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from pantry.expert import NoIntermediatePose, intermediate_pose, solve
from pantry.keys import INTERMEDIATE, N_CLASSES, TARGET
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.lookahead import LookaheadPolicy
from pantry.rollout.policies import TARGET_FIRST
from pantry.world import Scene, apply_move, move_violation, sample_scene
from tests.conftest import world_config

GRID = 0.02
STRATEGY = "staging"


class RandomScorer:
    """Probabilities drawn from the state's bytes: a function of the state, as a model's are.

    `levels` rounds them to a few values, so that many moves tie in the model's order and
    many continuations tie in length; `parking` weighs the intermediate class, so that the
    order often starts with a parking (where the lookahead judges) and walks into moves
    against the expert's rules and back to visited states.
    """

    def __init__(self, seed: int, levels: int | None = None, parking: float = 1.0) -> None:
        self.seed, self.levels, self.parking = seed, levels, parking

    def reset(self, scene: Scene) -> None:
        pass

    def probabilities(self, pos: np.ndarray) -> np.ndarray:
        state = zlib.crc32(np.round(pos, 6).tobytes())
        p = np.random.default_rng([self.seed, state]).random((len(pos), N_CLASSES))
        if self.levels is not None:
            p = np.floor(p * self.levels) + 1
        p[:, INTERMEDIATE] *= self.parking
        return (p / p.sum(axis=1, keepdims=True)).astype(np.float32)


def key(pos: np.ndarray) -> bytes:
    return np.round(pos, 6).tobytes()


class Reference:
    """The lookahead rule, plainly: see pantry.rollout.lookahead's docstring."""

    def __init__(self, scorer, width: int = 3, horizon: int = 15) -> None:
        self.scorer, self.width, self.horizon = scorer, width, horizon

    def reset(self, scene: Scene) -> None:
        self.scene = scene
        self.scorer.reset(scene)
        self.visited, self.parked = {key(scene.pos)}, set()
        self.budget, self.steps = 3 * scene.n, 0
        self.plan: list[tuple] = []
        self.plan_solves = False
        self.poses: dict[tuple[bytes, int], np.ndarray | None] = {}
        self.judged = 0  # states where the options were judged by their continuations

    def state(self, pos: np.ndarray) -> Scene:
        s = self.scene
        return Scene(s.object_types, s.sizes, pos, s.goal, s.table)

    def pose(self, pos: np.ndarray, node: int) -> np.ndarray | None:
        if (pos.tobytes(), node) not in self.poses:
            try:
                found = intermediate_pose(self.state(pos), node, STRATEGY, GRID)
            except NoIntermediatePose:
                found = None
            self.poses[pos.tobytes(), node] = found
        return self.poses[pos.tobytes(), node]

    def order(self, pos: np.ndarray) -> list[tuple[int, int]]:
        """The legal (node, kind) moves in the model's order, target moves it backs first."""
        state = self.state(pos)
        probs = self.scorer.probabilities(pos)
        at_goal, free = state.at_goal(), state.free()
        moves = []
        for node in range(state.n):
            if not at_goal[node] and move_violation(state, node, state.goal[node]) is None:
                moves.append((-float(probs[node, TARGET]), 2 * node, node, TARGET))
            if free[node]:
                moves.append((-float(probs[node, INTERMEDIATE]), 2 * node + 1, node, INTERMEDIATE))
        ranked = [(node, kind) for *_, node, kind in sorted(moves)]  # ties: lower node, target first
        first = [m for m in ranked if m[1] == TARGET and probs[m[0], TARGET] >= TARGET_FIRST]
        return first + [m for m in ranked if m not in first]

    def options(self, pos: np.ndarray, visited: set, parked: set, width: int) -> list[tuple]:
        """(node, kind, dest, after) of the first `width` moves of the verified rule's order."""
        at_goal = self.state(pos).at_goal()
        keeping, against, back = [], [], []
        for node, kind in self.order(pos):
            dest = self.scene.goal[node] if kind == TARGET else self.pose(pos, node)
            if dest is None:
                continue
            after = pos.copy()
            after[node] = dest
            move = (node, kind, dest, after)
            if key(after) in visited:
                back.append(move)
            elif at_goal[node] or (kind == INTERMEDIATE and node in parked):
                against.append(move)
            else:
                keeping.append(move)
        return ((keeping + against) or back[:1])[:width]

    def play_on(self, pos: np.ndarray, visited: set, parked: set, steps: int):
        """(moves to solve, moves played, solved) of the verified rule from `pos`, or None."""
        played = []
        while True:
            left = int(np.count_nonzero(~self.state(pos).at_goal()))
            if left == 0:
                return len(played), played, True
            if steps >= self.budget:
                return None
            if len(played) >= self.horizon:
                return len(played) + left, played, False
            options = self.options(pos, visited, parked, 1)
            if not options:
                return None
            node, kind, _, after = move = options[0]
            visited.add(key(after))
            if kind == INTERMEDIATE:
                parked.add(node)
            played.append(move)
            pos, steps = after, steps + 1

    def decide(self, pos: np.ndarray):
        options = self.options(pos, self.visited, self.parked, self.width)
        if not options:
            return None
        first = options[0]
        same = self.plan and self.plan[0][:2] == first[:2] and np.array_equal(self.plan[0][2], first[2])
        held = self.plan[1:] if same else None
        chosen, plan, solves = first, held or [], held is not None and self.plan_solves
        if len(options) > 1 and first[1] == INTERMEDIATE:
            self.judged += 1
            best = None
            for rank, (node, kind, _, after) in enumerate(options):
                if rank == 0 and held is not None and self.plan_solves:
                    judged = (len(held), held, True)
                else:
                    parked = self.parked | ({node} if kind == INTERMEDIATE else set())
                    judged = self.play_on(after, self.visited | {key(after)}, parked, self.steps + 1)
                if judged is not None and (best is None or judged[0] < best[0]):
                    best = (judged[0], rank, judged[1], judged[2])
            if best is None:
                plan, solves = [], False
            else:
                chosen, plan, solves = options[best[1]], best[2], best[3]
        self.plan, self.plan_solves = plan, solves
        node, kind, dest, after = chosen
        self.visited.add(key(after))
        if kind == INTERMEDIATE:
            self.parked.add(node)
        self.steps += 1
        return node, kind, dest


def episodes(policy, reference, scene: Scene) -> tuple[list, list]:
    """The decisions of the planner and of the reference through one episode each, side by side."""
    try:
        solution = solve(scene, STRATEGY, GRID)
    except NoIntermediatePose:
        solution = []
    expert = ExpertCache(STRATEGY, GRID, solution)
    policy.reset(scene, np.random.default_rng(0))
    reference.reset(scene)
    got, want = [], []
    state = scene.copy()
    for _ in range(3 * scene.n):
        decision = policy.decide(state, expert)
        wanted = reference.decide(state.pos)
        got.append(None if decision is None else (decision.node, decision.kind, decision.dest.tolist()))
        want.append(None if wanted is None else (wanted[0], wanted[1], wanted[2].tolist()))
        if decision is None or wanted is None or got[-1] != want[-1]:
            break
        state = apply_move(state, decision.node, decision.dest)
        if state.solved():
            break
    return got, want


CASES = [  # (objects, width, horizon, levels, parking): ties from levels; a short horizon estimates
    (4, 3, 15, None, 1.0),
    (6, 3, 15, 3, 4.0),
    (8, 3, 4, None, 3.0),
    (8, 2, 15, 2, 2.0),
    (12, 3, 15, 4, 3.0),
    (12, 3, 15, None, 1.0),
    (12, 3, 3, 3, 2.0),
    (10, 2, 5, None, 3.0),
]


@pytest.mark.parametrize(("n", "width", "horizon", "levels", "parking"), CASES)
def test_lookahead_makes_the_moves_of_its_plain_definition(
    n: int, width: int, horizon: int, levels: int | None, parking: float
) -> None:
    world = world_config()
    played = judged = 0
    for seed in range(4):
        scene = sample_scene(np.random.default_rng([seed, n, 24]), n, world)
        scorer = RandomScorer(seed, levels, parking)
        reference = Reference(scorer, width, horizon)
        got, want = episodes(LookaheadPolicy(scorer, width, horizon), reference, scene)
        assert got == want, f"seed {seed}: decision {len(got) - 1} differs"
        played, judged = played + len(got), judged + reference.judged
    assert played >= 4 * n and judged >= 2  # the cases do judge options by their continuations


def test_lookahead_makes_the_moves_of_its_plain_definition_with_a_trained_model(trained_run) -> None:
    """The same with the gnn a rollout uses (its numpy planning form) on a 0.9 m table."""
    from pantry.rollout.runner import build_policy, resolve_config
    from tests.rollout.conftest import rollout_config

    cfg, run = resolve_config(rollout_config(f"run={trained_run}", "policy=lookahead", "n_objects=10"))
    checked = 0
    for seed in range(3):
        scene = sample_scene(np.random.default_rng([seed, 10]), 10, cfg.world)
        policy = build_policy(cfg, run)
        got, want = episodes(policy, Reference(policy.scorer), scene)
        assert got == want, f"seed {seed}: decision {len(got) - 1} differs"
        checked += len(got)
    assert checked >= 10
