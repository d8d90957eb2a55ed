"""The simulator's verdict on an episode: is every object at its goal, as PyBullet has it?

    verdict = judge_goal(sim, goal, cfg)     # after sim.settle(): the settled bodies against the goal
    verdict.solved                           # every object within the tolerances below
    verdict.at_goal, verdict.error           # per object: inside them; metres from its goal pose

The robot's belief decides when an episode stops; this decides whether it succeeded.
An object is at its goal when its pose (footprint centre and bottom height, pantry's
convention, read from the body) lies within `sim.goal_tol` metres (Euclidean) of the
goal pose, it stands within `sim.goal_tilt_tol` radians of upright (or of upside
down: the bodies are uniform cuboids, which fill the same space), and its yaw is
within `sim.goal_yaw_tol` radians of the goal's (the goal is axis-aligned; a box
turned half a turn, or a quarter turn with a square footprint, covers the same
footprint). ravens judges its placing tasks alike: 1 cm and 15 degrees, and so
matches its identical blocks to their targets: objects of one size share their goal
poses out by the nearest assignment (`judge_goal`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from pantry.config import SimConfig
from pantry.sim.bullet import p
from pantry.sim.scene import SimScene

SQUARE_TOL = 1e-6  # metres: a footprint this close to square looks the same a quarter turn round


@dataclass
class GoalVerdict:
    """Per object: distance to the goal pose, tilt, yaw off the goal, and whether all are in tolerance."""

    error: np.ndarray  # (n,) metres between the settled pose and the goal pose
    tilt: np.ndarray  # (n,) radians from upright
    yaw: np.ndarray  # (n,) radians from the goal's yaw, up to the footprint's symmetry
    at_goal: np.ndarray  # (n,) bool

    @property
    def solved(self) -> bool:
        return bool(self.at_goal.all())


def signed_yaws(sim: SimScene) -> np.ndarray:
    """(n,) each body's turn about the vertical, radians in (-pi, pi] (its x axis from world x)."""
    out = np.empty(len(sim.body_ids))
    for i, body in enumerate(sim.body_ids):
        _, quat = p.getBasePositionAndOrientation(body, physicsClientId=sim.client)
        x_axis = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 0]
        out[i] = float(np.arctan2(x_axis[1], x_axis[0]))
    return out


def yaw_offsets(sim: SimScene) -> np.ndarray:
    """(n,) each body's turn from axis-aligned, folded by its footprint's symmetry (a half or quarter turn)."""
    square = np.abs(sim.sizes[:, 0] - sim.sizes[:, 1]) <= SQUARE_TOL
    period = np.where(square, np.pi / 2, np.pi)
    folded = signed_yaws(sim) % period
    return np.minimum(folded, period - folded)


def judge_goal(sim: SimScene, goal: np.ndarray, cfg: SimConfig) -> GoalVerdict:
    """The simulator's bodies as they stand now, against `goal` (n, 3): see the module docstring.

    Objects of one size look alike to the robot and to anyone judging the table, so their goal
    poses are shared out among their bodies by the assignment nearest in total (ravens matches its
    identical blocks to their targets alike); row i is then the body judged at goal pose i.
    """
    goal = np.asarray(goal, float)
    # A box turned upside down fills the space it filled upright (the sim's bodies are uniform
    # cuboids): its tilt is folded by the half turn, as its yaw is.
    tilts = sim.tilts()
    poses, tilts, yaws = sim.poses(), np.minimum(tilts, np.pi - tilts), yaw_offsets(sim)
    body = np.arange(len(goal))  # body[i]: the body judged against goal pose i
    _, group = np.unique(sim.sizes, axis=0, return_inverse=True)
    for g in np.unique(group):
        members = np.flatnonzero(group.ravel() == g)
        if len(members) > 1:
            cost = np.linalg.norm(poses[members][:, None] - goal[members][None], axis=2)  # body x goal
            rows, cols = linear_sum_assignment(cost)
            body[members[cols]] = members[rows]
    error = np.linalg.norm(poses[body] - goal, axis=1)
    tilt, yaw = tilts[body], yaws[body]
    at_goal = (error <= cfg.goal_tol) & (tilt <= cfg.goal_tilt_tol) & (yaw <= cfg.goal_yaw_tol)
    return GoalVerdict(error, tilt, yaw, at_goal)
