"""The policies a rollout can run: the expert, a trained model (raw or masked), and chance.

Each policy sees a state and returns a `Decision`: one object, a kind (target or
intermediate) and a destination, or None when it finds no move at all. The loop
that applies decisions and ends episodes is `pantry.rollout.runner`.

- `expert`: DESIGN.md section 3, labels by `analyse`, move by `expert_move`.
- `model`: the paper's iterative planner: the (object, kind) with the highest
  predicted probability over `target` and `intermediate` (`leave` is no move);
  the world may refuse it, which ends the episode.
- `masked`: the same probabilities, but only among the moves the world allows
  now (`pantry.rollout.legal`), best first: a learned heuristic inside a symbolic check.
- `ordered`: the masked ranking in the expert's order: a legal target move the model
  gives some probability of `target` before any parking (`ordered_moves`).
- `random`: a uniformly random move among the same candidates (seeded): the floor.
- `verified` (`pantry.rollout.verified`): the masked ranking, each move checked by the
  transition function and refused if it returns to a state of the episode.
- `lookahead` (`pantry.rollout.lookahead`): the verified rule's best few moves, each judged
  by playing the episode on in the world; the one whose continuation is shortest.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from pantry.expert import expert_move
from pantry.keys import INTERMEDIATE, TARGET
from pantry.rollout.expert_cache import ExpertCache
from pantry.rollout.legal import LegalMoves
from pantry.world import Scene

KINDS = (TARGET, INTERMEDIATE)  # the move kinds, in the column order of a (n, 2) move array
_KIND_COLUMNS = slice(TARGET, INTERMEDIATE + 1, INTERMEDIATE - TARGET)  # probs[:, KINDS] as a view
assert tuple(range(3)[_KIND_COLUMNS]) == KINDS
# `ordered`: a legal target move goes first from this probability of `target` on. Lower lets a
# move the model calls `leave` (it would surround a neighbour) jump the queue; higher parks
# objects whose goal a target move would free (n = 15: 1.003x the expert's steps at argmax,
# 0.999x at 0.2; n = 50: 1.05x and 1.03x).
TARGET_FIRST = 0.2


@dataclass
class Decision:
    """A policy's move in a state; `legal` False when the world refuses it.

    `dest` is where the object should go; for an intermediate move with no
    qualifying pose it is the object's own pose (nowhere to go).
    """

    node: int
    kind: int
    dest: np.ndarray  # (3,)
    legal: bool = True
    probs: np.ndarray | None = None  # (n, N_CLASSES) the model's class probabilities


class Policy:
    """Chooses moves for the states of one episode at a time."""

    name = "policy"
    uses_model = False

    def reset(self, scene: Scene, rng: np.random.Generator) -> None:
        """Start an episode on `scene`; `rng` is the episode's own random stream."""

    def decide(self, scene: Scene, expert: ExpertCache) -> Decision | None:
        raise NotImplementedError


class ExpertPolicy(Policy):
    """The labelling planner of DESIGN.md section 3."""

    name = "expert"

    def decide(self, scene: Scene, expert: ExpertCache) -> Decision:
        move = expert_move(scene, expert.labels(scene), expert.strategy, expert.grid_step)
        return Decision(move.node, move.kind, move.dest)


class ModelScorer:
    """A trained network as a per-step function: poses in, class probabilities (n, C) out.

    The feature buffer (pos, goal[, sizes][, the world's constants]) is built once per
    episode; a step copies
    the poses into it and runs the network's planning form for the episode's object
    count: `frozen_numpy(n)` where the network has one (gnn, mlp, baseline: numpy
    float32 and a numpy softmax, no torch call in a step at all), else `frozen(n)` or
    `forward` under `torch.inference_mode` (no autograd bookkeeping) and torch's softmax.
    """

    def __init__(self, model: torch.nn.Module, include_sizes: bool, min_gap: float | None = None) -> None:
        self.model = model.eval()
        self.include_sizes = include_sizes
        # a network that takes its world's constants (keys.WORLD_FEATURES) as inputs gets the
        # scene's table and clearance and this min_gap (a sampler constant, not the table's)
        self.min_gap = min_gap
        self._features = np.empty((0, 6), dtype=np.float32)
        self._x = torch.empty(0)
        self._batch = torch.empty(0, dtype=torch.int64)
        self._planners: dict[int, Callable[[], np.ndarray]] = {}  # per object count
        self._probabilities: Callable[[], np.ndarray] = self._not_reset

    def reset(self, scene: Scene) -> None:
        parts = [scene.pos, scene.goal] + ([scene.sizes] if self.include_sizes else [])
        if self.min_gap is not None:
            t = scene.table
            world = [t.width, t.depth, t.staging_depth, self.min_gap, t.gripper_clearance]  # WORLD_FEATURES
            parts.append(np.tile(np.asarray(world, dtype=np.float64), (scene.n, 1)))
        self._features = np.concatenate(parts, axis=1).astype(np.float32)  # (n, 6), (n, 9) or (n, 14)
        self._x = torch.from_numpy(self._features)  # shares the buffer
        self._batch = torch.zeros(scene.n, dtype=torch.int64)  # one complete graph
        if scene.n not in self._planners:
            self._planners[scene.n] = self._planner(scene.n)
        self._probabilities = self._planners[scene.n]

    def _planner(self, n: int) -> Callable[[], np.ndarray]:
        """The (n, C) float32 probabilities of the features in the buffer, by the fastest form."""
        with torch.inference_mode():
            numpy_form = getattr(self.model, "frozen_numpy", None)
            if numpy_form is not None:
                logits = numpy_form(n)
                return lambda: softmax(logits(self._features))
            frozen = getattr(self.model, "frozen", None)  # one-graph torch forms: same logits, less work
            torch_form = frozen(n) if frozen is not None else self._forward

        def probabilities() -> np.ndarray:
            with torch.inference_mode():
                return torch.softmax(torch_form(self._x), dim=1).numpy()

        return probabilities

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model(x, self._batch, 1)  # (n, C)

    def _not_reset(self) -> np.ndarray:
        raise RuntimeError("ModelScorer.reset(scene) must come before probabilities")

    def probabilities(self, pos: np.ndarray) -> np.ndarray:
        """(n, C) float32 softmax of the model's logits with the objects at `pos`."""
        self._features[:, :3] = pos  # float64 -> float32, as the datasets are read for training
        return self._probabilities()


def softmax(logits: np.ndarray) -> np.ndarray:
    """Row-wise softmax of float32 logits (n, C), shifted by the row maximum as torch's is."""
    exp = np.exp(logits - logits.max(axis=1, keepdims=True))
    exp /= exp.sum(axis=1, keepdims=True)
    return exp


class ModelPolicy(Policy):
    """The most probable target or intermediate move; illegal ones are not filtered, only judged."""

    name = "model"
    uses_model = True

    def __init__(self, scorer: ModelScorer) -> None:
        self.scorer = scorer

    def reset(self, scene: Scene, rng: np.random.Generator) -> None:
        self.scorer.reset(scene)
        self.legal = LegalMoves(scene)

    def decide(self, scene: Scene, expert: ExpertCache) -> Decision:
        probs = self.scorer.probabilities(scene.pos)
        node, kind = best_move(probs)
        # move_violation for just this object, at a fraction of its cost (see pantry.rollout.legal)
        target, free = self.legal.targets(scene.pos, np.array([node]))
        if kind == TARGET:
            return Decision(node, kind, scene.goal[node], bool(target[0]), probs)
        dest = expert.intermediate(scene, node)
        if dest is None:  # nowhere to park it: refused, and the arrow points nowhere
            return Decision(node, kind, scene.pos[node], False, probs)
        # A qualifying pose is legal for a free object (intermediate.qualifying checks the rest;
        # apply_move checks everything again and raises, as for a bug, if it ever were not).
        return Decision(node, kind, dest, bool(free[0]), probs)


class MaskedPolicy(ModelPolicy):
    """The model's best move among those the world allows now, falling back down its ranking."""

    name = "masked"

    def decide(self, scene: Scene, expert: ExpertCache) -> Decision | None:
        probs = self.scorer.probabilities(scene.pos)
        candidates = self.legal.candidates(scene.pos)
        return first_feasible(scene, expert, ranked_moves(probs, candidates), probs)


class OrderedPolicy(ModelPolicy):
    """The masked policy in the expert's order: a legal move to the goal before any parking."""

    name = "ordered"

    def decide(self, scene: Scene, expert: ExpertCache) -> Decision | None:
        probs = self.scorer.probabilities(scene.pos)
        candidates = self.legal.candidates(scene.pos)
        return first_feasible(scene, expert, ordered_moves(probs, candidates), probs)


class RandomPolicy(Policy):
    """A uniformly random move among the legal candidates, from the episode's own stream."""

    name = "random"

    def reset(self, scene: Scene, rng: np.random.Generator) -> None:
        self.legal = LegalMoves(scene)
        self.rng = rng

    def decide(self, scene: Scene, expert: ExpertCache) -> Decision | None:
        flat = np.flatnonzero(self.legal.candidates(scene.pos))
        # The first feasible move of a uniform shuffle is uniform over the feasible moves.
        return first_feasible(scene, expert, self.rng.permutation(flat), None)


def best_move(probs: np.ndarray) -> tuple[int, int]:
    """(node, kind) of the highest probability over target and intermediate (ties: lowest node)."""
    node, column = divmod(int(np.argmax(probs[:, KINDS])), len(KINDS))
    return node, KINDS[column]


def ranked_moves(probs: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """Flat (node * 2 + column) indices of the (n, 2) `candidates`, most probable first."""
    scores = np.where(candidates, probs[:, _KIND_COLUMNS], -1.0).ravel()  # probabilities are >= 0
    order = np.argsort(-scores, kind="stable")  # ties: lowest node, target before intermediate
    return order[: int(np.count_nonzero(candidates))]


def ordered_moves(probs: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """`ranked_moves` in the expert's order: the target moves of objects the model gives at
    least `TARGET_FIRST` probability of `target` go before every other move, each part most
    probable first.

    The expert parks an object only when no object can go to its goal (DESIGN.md section 3):
    a target move first often frees the goal of an object that would otherwise be parked.
    """
    order = ranked_moves(probs, candidates)
    node, column = np.divmod(order, len(KINDS))
    first = (column == 0) & (probs[node, TARGET] >= TARGET_FIRST)
    return np.concatenate([order[first], order[~first]])


def first_feasible(
    scene: Scene, expert: ExpertCache, order: np.ndarray, probs: np.ndarray | None
) -> Decision | None:
    """The first move in `order` (flat candidate indices) that can be made, or None."""
    for flat in order:
        node, column = divmod(int(flat), len(KINDS))
        if KINDS[column] == TARGET:
            return Decision(node, TARGET, scene.goal[node], True, probs)
        dest = expert.intermediate(scene, node)  # the only check left: a free object needs a pose
        if dest is not None:
            return Decision(node, INTERMEDIATE, dest, True, probs)
    return None
