"""The verified planner: the model proposes, the world's transition function checks, and a
memory of the episode keeps the loop from going round in circles.

The masked policy takes the model's best legal move. Greedy choices can cycle: park an
object, take it back, park it again, until the step budget runs out. The verified policy
walks down the same ranking and takes the first move that

1. the transition function accepts (`pantry.world.apply_move`, the exact check), and
2. leads to a state this episode has not been in yet (no loops), and
3. follows two of the expert's own rules: an object at its goal stays there, and no
   object is parked a second time (every object then moves at most twice: <= 2n steps).

Rules 2 and 3 are preferences: when no candidate satisfies them all, it takes the best
move that passes the transition check and avoids a visited state, then the best legal one.
"""

from __future__ import annotations

import numpy as np

from pantry.keys import INTERMEDIATE, TARGET
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.policies import KINDS, Decision, ModelPolicy, ModelScorer, ranked_moves
from pantry.world import Scene, apply_move
from pantry.world.geometry import GOAL_TOL
from pantry.world.transition import IllegalMoveError

KEY_DECIMALS = 6  # poses equal to a micrometre are the same state (the goal tolerance)


def state_key(pos: np.ndarray) -> bytes:
    return np.round(pos, KEY_DECIMALS).tobytes()


class VerifiedPolicy(ModelPolicy):
    """The model's ranking, checked move by move against the world and the episode's memory."""

    name = "verified"

    def __init__(self, scorer: ModelScorer) -> None:
        super().__init__(scorer)

    def reset(self, scene: Scene, rng: np.random.Generator) -> None:
        super().reset(scene, rng)
        self.visited = {state_key(scene.pos)}
        self.parked = np.zeros(scene.n, dtype=bool)  # objects moved to an intermediate pose

    def decide(self, scene: Scene, expert: ExpertCache) -> Decision | None:
        probs = self.scorer.probabilities(scene.pos)
        candidates = self.legal.candidates(scene.pos)
        at_goal = np.all(np.abs(scene.pos - scene.goal) <= GOAL_TOL, axis=1)
        fallback: list[Decision] = []  # legal, new state, but against an expert rule
        last_resort: Decision | None = None  # legal, but back to a visited state
        for flat in ranked_moves(probs, candidates):
            node, column = divmod(int(flat), len(KINDS))
            kind = KINDS[column]
            dest = scene.goal[node] if kind == TARGET else expert.intermediate(scene, node)
            if dest is None:
                continue
            try:
                after = apply_move(scene, node, dest)  # the exact check of the world
            except IllegalMoveError:
                continue
            decision = Decision(node, kind, dest, True, probs)
            if state_key(after.pos) in self.visited:
                last_resort = last_resort or decision
                continue
            if at_goal[node] or (kind == INTERMEDIATE and self.parked[node]):
                fallback.append(decision)
                continue
            return self._take(decision, after.pos)
        if fallback:
            chosen = fallback[0]
            after = scene.pos.copy()
            after[chosen.node] = chosen.dest
            return self._take(chosen, after)
        return last_resort

    def _take(self, decision: Decision, after: np.ndarray) -> Decision:
        self.visited.add(state_key(after))
        if decision.kind == INTERMEDIATE:
            self.parked[decision.node] = True
        return decision
