"""The expert's view of the states of one episode, memoised by pose.

Every rollout step logs the expert's labels of the state it is in, and a policy
that parks an object needs an intermediate pose; both are pure functions of the
poses (sizes and goals are fixed for an episode) and by far the costliest part
of a step (milliseconds at n = 15, against a fraction of one for the model). The
cache starts from the expert's own solution of the scene, which a good policy
mostly retraces, so those states cost nothing a second time.
"""

from __future__ import annotations

import numpy as np

from pantry.expert import NoIntermediatePose, Step, analyse, intermediate_pose
from pantry.expert.labels import analyse_arrays
from pantry.keys import INTERMEDIATE
from pantry.world import Scene
from pantry.world.geometry import box_corners


class ExpertCache:
    """Labels and intermediate poses for the states of one scene, computed once per state."""

    def __init__(self, strategy: str, grid_step: float, solution: list[Step] = ()) -> None:
        self.strategy = strategy
        self.grid_step = grid_step
        self._labels: dict[bytes, np.ndarray] = {}
        self._poses: dict[tuple[bytes, int], np.ndarray | None] = {}
        for step in solution:
            key = step.pos.tobytes()
            self._labels[key] = step.labels
            if step.move.kind == INTERMEDIATE:
                self._poses[key, step.move.node] = step.move.dest

    def labels(self, scene: Scene) -> np.ndarray:
        """(n,) int8 expert label codes of `scene` (DESIGN.md section 3)."""
        key = scene.pos.tobytes()
        if key not in self._labels:
            self._labels[key] = analyse(scene).labels
        return self._labels[key]

    def labels_of(self, scene: Scene, positions: list[np.ndarray]) -> list[np.ndarray]:
        """`labels` of `scene` with its objects at each of `positions` ((n, 3) float64 each).

        The states not in the cache are labelled in one batched `analyse_arrays` call
        (rows are independent: the same labels as `analyse` one state at a time), so a
        rollout that labels an episode's states at its end pays numpy's per-call cost once.
        """
        keys = [pos.tobytes() for pos in positions]
        todo: dict[bytes, np.ndarray] = {}
        for key, pos in zip(keys, positions, strict=True):
            if key not in self._labels:
                todo.setdefault(key, pos)
        if todo:
            pos = np.stack(list(todo.values()))  # (T, n, 3)
            shape = pos.shape
            sizes = np.broadcast_to(scene.sizes, shape)
            goal = np.broadcast_to(scene.goal, shape)
            lo, hi = box_corners(pos, sizes)
            goal_lo, goal_hi = (np.broadcast_to(c, shape) for c in scene.goal_corners())
            facts = analyse_arrays(pos, goal, lo, hi, goal_lo, goal_hi, scene.table)
            for key, labels in zip(todo, facts.labels, strict=True):
                self._labels[key] = labels
        return [self._labels[key] for key in keys]

    def intermediate(
        self, scene: Scene, node: int, terms: tuple[np.ndarray, np.ndarray] | None = None
    ) -> np.ndarray | None:
        """The intermediate pose of `node` by the configured strategy, or None if none qualifies.

        `terms`: the scan's terms of this state and object, if the caller has them (see
        `intermediate_pose`).
        """
        key = (scene.pos.tobytes(), node)
        if key not in self._poses:
            try:
                self._poses[key] = intermediate_pose(scene, node, self.strategy, self.grid_step, terms)
            except NoIntermediatePose:
                self._poses[key] = None
        return self._poses[key]
