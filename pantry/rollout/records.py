"""The records of one closed-loop rollout episode, as the log writes and the replay reads them.

Plain dataclasses over float64 numpy arrays. A pose is `(x, y, z)`: `x, y` the centre
of the box footprint, `z` the height of its bottom face (DESIGN.md section 2).
Constructors coerce arrays to their dtype and check shapes, so a record that exists
is well formed; equality compares arrays element-wise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pantry import keys
from pantry.records_equal import records_equal


def _array(value: object, dtype: type, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.array(value, dtype=dtype)  # a copy: records never alias the caller's buffers
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    return array


@dataclass(frozen=True)
class Table:
    """The table: work area x in [0, width], y in [0, depth]; staging strip behind it."""

    width: float
    depth: float
    staging_depth: float

    def __post_init__(self) -> None:
        for name in ("width", "depth", "staging_depth"):
            value = float(getattr(self, name))
            if not value > 0:
                raise ValueError(f"table {name} must be > 0, got {value!r}")
            object.__setattr__(self, name, value)


@dataclass(eq=False)
class EpisodeHeader:
    """What an episode starts from: the objects, their start and goal poses, the table."""

    episode: int
    seed: int
    n_objects: int
    policy: str
    object_types: list[str]
    sizes: np.ndarray  # (n, 3) box extents
    start: np.ndarray  # (n, 3) poses
    goals: np.ndarray  # (n, 3) poses
    table: Table

    def __post_init__(self) -> None:
        self.episode, self.seed = int(self.episode), int(self.seed)
        n = self.n_objects = int(self.n_objects)
        if n < 1:
            raise ValueError(f"n_objects must be >= 1, got {n!r}")
        self.object_types = [str(t) for t in self.object_types]
        if len(self.object_types) != n:
            raise ValueError(f"object_types must have {n} entries, got {len(self.object_types)}")
        self.sizes = _array(self.sizes, np.float64, (n, 3), "sizes")
        self.start = _array(self.start, np.float64, (n, 3), "start")
        self.goals = _array(self.goals, np.float64, (n, 3), "goals")

    __eq__ = records_equal


@dataclass(eq=False)
class Move:
    """One pick-and-place: object `node` to `dest`; `kind` is TARGET or INTERMEDIATE."""

    node: int
    kind: int
    dest: np.ndarray  # (3,) pose

    def __post_init__(self) -> None:
        self.node, self.kind = int(self.node), int(self.kind)
        if self.kind not in (keys.TARGET, keys.INTERMEDIATE):
            raise ValueError(
                f"move kind must be {keys.TARGET} (target) or {keys.INTERMEDIATE} (intermediate), "
                f"got {self.kind!r}"
            )
        self.dest = _array(self.dest, np.float64, (3,), "dest")

    __eq__ = records_equal


@dataclass(eq=False)
class StepRecord:
    """One state of an episode, what the policy saw in it, and the move it chose.

    `labels` are the expert's labels for the state when known; `probs` the model's
    per-object class probabilities (None for the expert and random policies);
    `move` None for a state in which nothing was moved (e.g. the solved final state);
    `legal` whether the move was legal in this state.
    """

    episode: int
    step: int
    poses: np.ndarray  # (n, 3)
    labels: np.ndarray | None = None  # (n,) int8 label codes
    probs: np.ndarray | None = None  # (n, N_CLASSES)
    move: Move | None = None
    legal: bool = True

    def __post_init__(self) -> None:
        self.episode, self.step, self.legal = int(self.episode), int(self.step), bool(self.legal)
        self.poses = np.array(self.poses, dtype=np.float64)
        if self.poses.ndim != 2 or self.poses.shape[1] != 3:
            raise ValueError(f"poses must have shape (n, 3), got {self.poses.shape}")
        n = self.poses.shape[0]
        if self.labels is not None:
            self.labels = _array(self.labels, np.int8, (n,), "labels")
        if self.probs is not None:
            self.probs = _array(self.probs, np.float64, (n, keys.N_CLASSES), "probs")
        if self.move is not None and not 0 <= self.move.node < n:
            raise ValueError(f"move node must be in [0, {n}), got {self.move.node}")

    @property
    def classes(self) -> np.ndarray | None:
        """The class to show per object: the model's argmax if it predicted, else the labels."""
        if self.probs is not None:
            return np.argmax(self.probs, axis=1).astype(np.int8)
        return self.labels

    __eq__ = records_equal


@dataclass(frozen=True)
class Outcome:
    """How an episode ended, and how it compares with the expert."""

    episode: int
    success: bool
    steps: int
    expert_steps: int
    illegal_moves: int
    reason: str  # one of keys.OUTCOME_REASONS

    def __post_init__(self) -> None:
        reasons = keys.OUTCOME_REASONS + keys.SIM_OUTCOME_REASONS
        if self.reason not in reasons:
            raise ValueError(f"reason must be one of {reasons}, got {self.reason!r}")
        for name in ("episode", "steps", "expert_steps", "illegal_moves"):
            object.__setattr__(self, name, int(getattr(self, name)))
        object.__setattr__(self, "success", bool(self.success))


@dataclass(eq=False)
class Episode:
    """A whole episode: header, states in order, outcome (None if the log stopped first)."""

    header: EpisodeHeader
    steps: list[StepRecord] = field(default_factory=list)
    outcome: Outcome | None = None
    sim: dict = field(default_factory=dict)  # step -> pantry.sim.loop_log.SimObservation (simulated only)

    __eq__ = records_equal


@dataclass(frozen=True)
class StepArrays:
    """The arrays of consecutive steps of one episode, stacked once for the log's encoders.

    `predicted` lists the steps with probabilities and `moving` those with a move, in
    step order; `probs` and `dests` hold theirs.
    """

    poses: np.ndarray  # (T, n, 3)
    predicted: list[int]
    probs: np.ndarray  # (len(predicted), n, N_CLASSES)
    moving: list[int]
    dests: np.ndarray  # (len(moving), 3)

    @classmethod
    def of(cls, steps: Sequence[StepRecord]) -> StepArrays:
        n = steps[0].poses.shape[0] if steps else 0
        predicted = [t for t, step in enumerate(steps) if step.probs is not None]
        moving = [t for t, step in enumerate(steps) if step.move is not None]

        def stacked(arrays: list[np.ndarray], shape: tuple[int, ...]) -> np.ndarray:
            # np.concatenate, not np.stack: for a few dozen small arrays it costs a third
            return np.concatenate(arrays).reshape(shape) if arrays else np.empty(shape)

        return cls(
            poses=stacked([step.poses for step in steps], (len(steps), n, 3)),
            predicted=predicted,
            probs=stacked([steps[t].probs for t in predicted], (len(predicted), n, keys.N_CLASSES)),
            moving=moving,
            dests=stacked([steps[t].move.dest for t in moving], (len(moving), 3)),
        )
