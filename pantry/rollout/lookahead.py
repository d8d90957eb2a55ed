"""The lookahead planner: the model proposes its best few moves, the world checks them, and each
is judged by where it leads: the episode played on to the end in the world.

The verified policy (`pantry.rollout.verified`) takes the first move of the model's ranking
that the world accepts and that keeps its rules (no state twice, an object at its goal stays,
nobody parked twice). Greedy choices of that kind waste moves: park an object now whose goal
a move later would have freed. This planner is the rollout algorithm of dynamic programming
(Bertsekas) with the verified rule as its base policy. In each state it takes the first
`width` moves of the verified rule's order, and for each one plays the verified rule on from
the state it leads to, inside the world's transition function (`LegalMoves`, the rollout's
exact form of it), until the scene is solved, no move is left or the step budget is spent. It
takes the move whose continuation solves the scene in the fewest moves; ties go to the
model's ranking, and when no continuation solves it, to the verified rule's own choice.

The verified rule here ranks in the expert's order (`policies.ordered_moves`: a legal move to
the goal that the model backs before any parking), and alternatives are judged only where it
would park an object: every move beyond one per object is a parking, so that is where moves
are won or lost (at 15 objects judging every state gave the same plans at three times the
cost).

The continuation of the move taken is kept as the plan. In the next state the first of the
verified rule's moves is that plan's next move, whose continuation is the rest of the plan:
it is not played again, and a move is only taken instead when its continuation is strictly
shorter. So the plan never gets longer, and an episode never takes more moves than the
verified rule alone takes from its first state (tests check it).

What makes it affordable (each exact: tests/rollout/test_lookahead_reference.py holds the
planner to a plain form of this rule, move for move): a continuation's state is one move
from the last, so its legality (`LegalMoves.moved`) works out only the moved object's pairs;
a move against the expert's rules gets its pose scan only when it is needed; and a
continuation stops once it can no longer beat the best one judged in that state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pantry.keys import INTERMEDIATE, TARGET
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.legal import Relations
from pantry.rollout.policies import KINDS, Decision, ModelPolicy, ModelScorer, ordered_moves
from pantry.rollout.verified import state_key
from pantry.world import Scene
from pantry.world.geometry import GOAL_TOL

WIDTH = 3  # moves judged per state: the model's best three cover nearly every better move
HORIZON = 15  # moves a continuation plays before what is left is estimated (n = 50: 1.000x at 15, 1.002x played to the end, 4x slower)
BUDGET_FACTOR = 3  # a continuation ends unsolved after this many moves per object, the rollout's budget


@dataclass
class Memory:
    """What the verified rule remembers of an episode: the states seen, the objects parked."""

    visited: set[bytes]
    parked: np.ndarray  # (n,) bool

    def copy(self) -> Memory:
        return Memory(set(self.visited), self.parked.copy())

    def take(self, node: int, kind: int, after: np.ndarray) -> None:
        self.visited.add(state_key(after))
        if kind == INTERMEDIATE:
            self.parked[node] = True


@dataclass
class Option:
    """A move of the verified rule's order and the state it leads to."""

    node: int
    kind: int
    dest: np.ndarray
    after: np.ndarray  # (n, 3) poses after the move
    before: Relations  # `LegalMoves.relations` of the state the move is made in


class LookaheadPolicy(ModelPolicy):
    """The best of the verified rule's first `width` moves, each judged by playing the episode on."""

    name = "lookahead"

    def __init__(self, scorer: ModelScorer, width: int = WIDTH, horizon: int = HORIZON) -> None:
        super().__init__(scorer)
        if width < 1 or horizon < 1:
            raise ValueError(f"width and horizon must be >= 1, got {width!r} and {horizon!r}")
        self.width = width
        self.horizon = horizon

    def reset(self, scene: Scene, rng: np.random.Generator) -> None:
        super().reset(scene, rng)
        self.scene = scene
        self.memory = Memory({state_key(scene.pos)}, np.zeros(scene.n, dtype=bool))
        self.budget = BUDGET_FACTOR * scene.n
        self.steps = 0
        self.plan: list[Option] = []  # the moves after the one just taken, as last judged
        self.plan_solves = False
        self.plan_end: _End | None = None  # where the plan's continuation stopped at the horizon
        self.continuations = 0  # continuations played (a cost figure for benchmarks)
        self.last: Option | None = None  # the move taken last

    def decide(self, scene: Scene, expert: ExpertCache) -> Decision | None:
        probs = self.scorer.probabilities(scene.pos)
        last = self.last  # the state the last move led to, one move from the one before
        if last is not None and np.array_equal(last.after, scene.pos):
            relations = self.legal.moved(last.before, scene.pos, last.node)
        else:  # the first state, or the world put the object elsewhere
            relations = self.legal.relations(scene.pos)
        options = self.options(scene.pos, relations, probs, expert, self.memory, self.width)
        if not options:
            return None
        # The plan held continues with the verified rule's first move here: its rest is known.
        held = self.plan[1:] if self.plan and _same_move(self.plan[0], options[0]) else None
        chosen, plan, solves = options[0], held or [], held is not None and self.plan_solves
        end = self.plan_end if held is not None else None
        if len(options) > 1 and options[0].kind == INTERMEDIATE:
            best: tuple[int, int, list[Option], bool, _End | None] | None = None  # (figure, rank, plan, ...)
            for rank, option in enumerate(options):
                if rank == 0 and held is not None and self.plan_solves:
                    judged: _Judged | None = (len(held), held, True, None)
                elif rank == 0 and held is not None and self.plan_end is not None:
                    # Played again, its continuation would make the held moves (the same states
                    # and memory): it goes on from where it stopped instead, one move short.
                    memory, last, steps = self.plan_end
                    judged = self.continue_from(last, expert, memory.copy(), steps, None, held)
                else:
                    memory = self.memory.copy()
                    memory.take(option.node, option.kind, option.after)
                    bound = None if best is None else best[0]
                    judged = self.continue_from(option, expert, memory, self.steps + 1, bound)
                if judged is not None and (best is None or judged[0] < best[0]):
                    best = (judged[0], rank, judged[1], judged[2], judged[3])
            if best is None:  # no continuation gets anywhere: the verified rule's choice
                plan, solves, end = [], False, None
            else:
                chosen, plan, solves, end = options[best[1]], best[2], best[3], best[4]
        self.plan, self.plan_solves = plan, solves
        self.plan_end = end
        self.last = chosen
        self.memory.take(chosen.node, chosen.kind, chosen.after)
        self.steps += 1
        return Decision(chosen.node, chosen.kind, chosen.dest, True, probs)

    def continue_from(
        self,
        first: Option,
        expert: ExpertCache,
        memory: Memory,
        steps: int,
        bound: int | None = None,
        played: list[Option] | None = None,
    ) -> _Judged | None:
        """Play the verified rule from the state `first` leads to (after `steps` moves of the
        episode), after the moves `played` (none: a new continuation; else `first` is the
        last of them and `memory` what it left).

        (moves to solve the scene from there, the moves played, whether they solve it, and
        where it stopped at the horizon): exact when they do; past `horizon` moves, those
        played plus one per object not at its goal then (each needs at least one more move).
        None when the rule gets stuck or runs out of the step budget, and as soon as the
        continuation cannot come out below `bound`: whatever follows, its figure is at least
        the moves played plus the objects not at their goals (each of those needs a move, and
        past the horizon each move played beyond that count is one more), and only a
        strictly smaller figure is ever taken.
        """
        moves: list[Option] = list(played or [])
        self.continuations += 1
        pos, option = first.after, first
        while True:
            at_goal = np.all(np.abs(pos - self.scene.goal) <= GOAL_TOL, axis=1)
            if at_goal.all():
                return len(moves), moves, True, None
            left = int(np.count_nonzero(~at_goal))
            if bound is not None and len(moves) + left >= bound:
                return None
            if steps >= self.budget:
                return None
            if len(moves) >= self.horizon:
                return len(moves) + left, moves, False, (memory, option, steps)
            probs = self.scorer.probabilities(pos)
            relations = self.legal.moved(option.before, pos, option.node)
            options = self.options(pos, relations, probs, expert, memory, 1)
            if not options:
                return None
            option = options[0]
            memory.take(option.node, option.kind, option.after)
            moves.append(option)
            pos = option.after
            steps += 1

    def options(
        self,
        pos: np.ndarray,
        relations: Relations,
        probs: np.ndarray,
        expert: ExpertCache,
        memory: Memory,
        width: int,
    ) -> list[Option]:
        """The first `width` moves of the verified rule's order at `pos` (whose
        `LegalMoves.relations` are `relations`).

        The order of `VerifiedPolicy`: down the model's ranking of the legal moves, first
        those that keep every rule, then those that lead to a new state against an expert
        rule, then one back to a visited state. Legality is `LegalMoves`' (a target move
        among the candidates is legal; an intermediate one is, with a qualifying pose).

        A move against a rule is set aside unjudged: its pose scan (the costly part) runs
        only when fewer than `width` moves keep every rule. At 50 objects most free objects
        stand at their goals, so this spares dozens of scans a state and changes no answer
        (the scans are pure functions of the state, and the revisit taken is still the
        first of the order).
        """
        state = Scene(self.scene.object_types, self.scene.sizes, pos, self.scene.goal, self.scene.table)
        at_goal = np.all(np.abs(pos - self.scene.goal) <= GOAL_TOL, axis=1)
        kept: list[Option] = []
        against: list[tuple[int, int, int]] = []  # (rank, node, kind) against a rule: judged if needed
        revisit: tuple[int, Option] | None = None  # (rank in the order, option): the first one

        def option_of(node: int, kind: int) -> Option | None:
            if kind == TARGET:
                dest = self.scene.goal[node]
            else:  # the scan's side cover is the legality check's: not worked out again
                dest = expert.intermediate(state, node, self.legal.scan_terms(relations, node))
            if dest is None:
                return None
            after = pos.copy()
            after[node] = dest
            return Option(node, kind, dest, after, relations)

        for rank, flat in enumerate(ordered_moves(probs, self.legal.candidates_of(relations, pos))):
            node, column = divmod(int(flat), len(KINDS))
            kind = KINDS[column]
            if at_goal[node] or (kind == INTERMEDIATE and memory.parked[node]):
                against.append((rank, node, kind))
                continue
            option = option_of(node, kind)
            if option is None:
                continue
            if state_key(option.after) in memory.visited:
                revisit = revisit or (rank, option)
            else:
                kept.append(option)
                if len(kept) == width:
                    return kept
        ordered = kept
        for rank, node, kind in against:
            option = option_of(node, kind)
            if option is None:
                continue
            if state_key(option.after) in memory.visited:
                if revisit is None or rank < revisit[0]:
                    revisit = (rank, option)
            else:
                ordered.append(option)
                if len(ordered) == width:
                    return ordered
        if not ordered and revisit is not None:
            ordered = [revisit[1]]
        return ordered


_End = tuple[Memory, Option, int]  # a continuation stopped at the horizon: its memory, last move, steps
_Judged = tuple[int, list[Option], bool, _End | None]  # continue_from's answer


def _same_move(a: Option, b: Option) -> bool:
    return a.node == b.node and a.kind == b.kind and np.array_equal(a.dest, b.dest)
