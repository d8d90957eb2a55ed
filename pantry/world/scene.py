"""A scene: the objects, where they stand now and where they should end up."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pantry.world.geometry import GOAL_TOL, box_corners, rests_on, surrounded


@dataclass(frozen=True)
class Table:
    """The work area `[0, width] x [0, depth]` and the staging strip behind it."""

    width: float = 0.8
    depth: float = 0.6
    staging_depth: float = 0.3
    gripper_clearance: float = 0.03

    @property
    def total_depth(self) -> float:
        return self.depth + self.staging_depth


@dataclass
class Scene:
    """One state of the world: object types, sizes, current poses and goal poses.

    Arrays are float64 of shape (n, 3). `pos` changes as objects move; the rest
    is fixed for an episode.
    """

    object_types: list[str]
    sizes: np.ndarray
    pos: np.ndarray
    goal: np.ndarray
    table: Table = field(default_factory=Table)

    def __post_init__(self) -> None:
        self.sizes = np.asarray(self.sizes, dtype=np.float64).reshape(-1, 3)
        self.pos = np.asarray(self.pos, dtype=np.float64).reshape(-1, 3)
        self.goal = np.asarray(self.goal, dtype=np.float64).reshape(-1, 3)
        n = len(self.object_types)
        if not (len(self.sizes) == len(self.pos) == len(self.goal) == n):
            raise ValueError(
                f"scene arrays disagree on the object count: {n} types, {len(self.sizes)} sizes, "
                f"{len(self.pos)} poses, {len(self.goal)} goals"
            )

    @property
    def n(self) -> int:
        return len(self.object_types)

    def copy(self) -> Scene:
        return Scene(
            list(self.object_types), self.sizes.copy(), self.pos.copy(), self.goal.copy(), self.table
        )

    def corners(self) -> tuple[np.ndarray, np.ndarray]:
        return box_corners(self.pos, self.sizes)

    def goal_corners(self) -> tuple[np.ndarray, np.ndarray]:
        return box_corners(self.goal, self.sizes)

    def at_goal(self) -> np.ndarray:
        """(n,) whether each object stands at its goal."""
        return np.all(np.abs(self.pos - self.goal) <= GOAL_TOL, axis=1)

    def solved(self) -> bool:
        return bool(self.at_goal().all())

    def rests_on(self) -> np.ndarray:
        """(n, n): entry [j, i] says object j rests on object i."""
        return rests_on(*self.corners())

    def surrounded(self) -> np.ndarray:
        return surrounded(*self.corners(), self.table.gripper_clearance)

    def free(self) -> np.ndarray:
        """(n,) graspable: nothing rests on the object and it is not surrounded."""
        covered = self.rests_on().any(axis=0)
        return ~covered & ~self.surrounded()
