"""The rollout's world when it runs in the simulator: camera -> perception -> policy -> arm.

    world = SimWorld(cfg)             # cfg.perception: truth | camera; cfg.executor: teleport | arm
    state = world.reset(scene)        # the scene's bodies, settled; the robot's belief
    state = world.observe(state)      # what the policy sees this step
    reason = world.execute(i, dest)   # "" or a keys.SIM_FAILURES reason

The policy plans on the robot's belief, a pantry Scene. Each step perception (or
the simulator's own poses, with perception=truth) measures where the objects are;
each measured height is first put on the support under it (the table, or the
believed top of the box under its footprint centre); then a measured pose within
`SNAP_TOL` (widened under depth noise, `NOISE_GATE`) of the object's goal or of
where the robot last believed it is taken to be that pose (data association: the
world's rules compare poses to 1e-6, no sensor does), else the measurement itself
is believed. An object perception missed (its
top hidden under the box it carries, or behind another) keeps its last belief: a
remembered pose, not a measured one. The belief at an episode's start is the
scene's start state: the robot is told the layout it starts from, as pantry's
scene says, and the camera checks it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pantry import keys
from pantry.config import RolloutConfig
from pantry.expert.intermediate import qualifying, staging_grid, table_grid
from pantry.rollout.sim_log import SimObservation, quaternion, segmentation_codes
from pantry.sim.arm import Arm, judge
from pantry.sim.camera import Camera
from pantry.sim.goal import GoalVerdict, judge_goal
from pantry.sim.perception import perceive
from pantry.sim.scene import SimScene
from pantry.sim.stability import stands
from pantry.world import Scene

SNAP_TOL = 0.01  # metres: a measurement this close to the goal or the belief is taken as it
# Under depth noise the gate widens by this many of a pixel's depth std at the object's range: the
# top face's band then takes in side-face pixels, and the estimate drifts by several mm toward the
# camera (0.5 % noise: 10 mm off a staged cracker box made the belief jump, and the grasp slipped).
NOISE_GATE = 2.0
PARK_TRIES = 8  # other qualifying intermediate poses the arm tries when it cannot make the chosen one
PARK_SPACING = 0.03  # metres between the intermediate poses tried (the grid's neighbours fail alike)
USUAL, TIGHT = (False,), (True,)  # Arm.move's grasp searches: the usual one, the tight fallback alone
STABLE_MARGIN = 0.003  # metres: scenes whose stacks' centres of mass come closer to an edge are skipped


@dataclass
class StepCost:
    """Seconds per part of one step."""

    render: float = 0.0
    perception: float = 0.0
    planning: float = 0.0
    arm: float = 0.0


@dataclass
class SimStats:
    """What an episode in the simulator measured, beside the rollout's own counts."""

    failure: str = ""  # "" or the reason of the move that failed
    pose_errors: list[float] = field(default_factory=list)  # metres, per seen object per step
    missed: int = 0  # object-steps perception did not see
    drift: float = 0.0  # metres: the largest gap between the settled world and the planner's state
    path_length: float = 0.0  # metres the hand travelled
    duration: float = 0.0  # seconds of arm motion at the configured speed
    cost: list[StepCost] = field(default_factory=list)
    # The episode's end (SimWorld.finish): the robot's own verdict, and the settled simulator's.
    belief_solved: bool = False
    verdict: GoalVerdict | None = None


def physically_stable(scene: Scene, solution: list) -> bool:
    """Whether every state of the expert's solution, and the goal, stands under gravity.

    pantry's support rule admits stacks whose centre of mass overhangs their carrier, and
    a stack can also stand only thanks to a box on top that a later move takes away:
    the simulator topples both (pantry.sim.stability), so such scenes are skipped.
    """
    states = [step.pos for step in solution] + [scene.goal]
    return all(stands(pos, scene.sizes, STABLE_MARGIN) for pos in states)


class SimWorld:
    """One physics client, its arm and cameras, for every episode of a rollout."""

    def __init__(self, cfg: RolloutConfig) -> None:
        self.cfg = cfg
        self.sim = SimScene(cfg.sim)
        self.arm = Arm(self.sim) if cfg.executor == "arm" else None
        self.cameras = [Camera(cfg.sim.camera)]
        if cfg.sim.camera.second_view:
            self.cameras.append(Camera(cfg.sim.camera, mirrored=True))
        self.background = set()
        self.rng = np.random.default_rng(0)
        self.belief: np.ndarray | None = None
        self.stats = SimStats()
        self.frames: list = []
        self.observations = 0  # observe() calls this episode: observation k is of step k
        self.last: SimObservation | None = None  # the latest, for the log
        self.path = (np.zeros((0, 3)), np.zeros((0, 4)))  # the hand's path in the latest move
        self.placed: np.ndarray | None = None  # where the latest move put its object

    def close(self) -> None:
        self.sim.close()

    def reset(self, scene: Scene, seed: list[int]) -> None:
        self.sim.load(scene)
        self.background = set(self.sim.table_ids) | ({self.arm.panda.body} if self.arm else set())
        if self.arm is not None:
            self.arm.go_home()
        self.sim.settle()
        self.rng = np.random.default_rng(seed)
        self.belief = scene.pos.copy()
        self.stats = SimStats()
        self.observations = 0
        self.last = None

    def observe(self, state: Scene) -> Scene:
        """The robot's belief now (see the module docstring); records pose error and drift."""
        cost = StepCost()
        self.stats.cost.append(cost)
        truth = self.sim.poses()
        self.stats.drift = max(self.stats.drift, float(np.abs(truth - state.pos).max()))
        if self.cfg.perception == "camera":
            self.frames = [camera.render(self.sim.client, self.rng) for camera in self.cameras]
            cost.render = sum(f.render_time for f in self.frames)
            estimate = perceive(self.frames, self.cameras, self.background, state.sizes, self.belief)
            cost.perception = estimate.time
            measured, seen = estimate.pos, estimate.seen
            errors = np.linalg.norm(measured[seen] - truth[seen], axis=1)
            self.stats.pose_errors += errors.tolist()
            self.stats.missed += int((~seen).sum())
            # A partly hidden top face shifts the estimate by up to half the hidden part.
            hidden = np.clip(state.sizes[:, :2] - estimate.extent, 0.0, None) / 2
            ranges = np.linalg.norm(np.where(seen[:, None], measured, 0.0) - self.cameras[0].eye, axis=1)
            gate = SNAP_TOL + NOISE_GATE * self.cfg.sim.camera.depth_noise * ranges
        else:
            measured, seen = truth, np.ones(state.n, dtype=bool)
            hidden = np.zeros((state.n, 2))
            gate = np.full(state.n, SNAP_TOL)
        self._record(state.n, truth, measured, seen)
        tol = np.concatenate([hidden, np.zeros((state.n, 1))], axis=1) + gate[:, None]  # (n, 3)
        # Boxes rest on the table or on a box: each measured height goes onto the support under
        # it before it is compared, so a height error alone never moves a box off its goal.
        proposed = self.belief.copy()
        proposed[seen] = measured[seen]
        proposed = _on_supports(proposed, state.sizes)
        belief = self.belief.copy()
        for i in np.flatnonzero(seen):
            if (np.abs(proposed[i] - state.goal[i]) <= tol[i]).all():
                belief[i] = state.goal[i]
            elif (np.abs(proposed[i] - self.belief[i]) > tol[i]).any():
                belief[i] = proposed[i]
        belief = _on_supports(belief, state.sizes)
        self.belief = belief
        out = state.copy()
        out.pos = belief.copy()
        return out

    def finish(self, state: Scene) -> bool:
        """The episode's verdict: settle the simulator and judge every body against its goal.

        `state` is the robot's belief at the end; its verdict is kept beside the simulator's
        (SimStats.belief_solved, .verdict). The returned success is the simulator's alone, so a
        success the simulator contradicts cannot be reported.
        """
        self.sim.settle()
        self.stats.belief_solved = bool(state.solved())
        self.stats.verdict = judge_goal(self.sim, state.goal, self.cfg.sim)
        return self.stats.verdict.solved

    def _record(self, n: int, truth: np.ndarray, measured: np.ndarray, seen: np.ndarray) -> None:
        """Keep this step's observation for the log (first camera only)."""
        perceived = np.where(seen[:, None], measured, np.nan)
        obs = SimObservation(-1, self.observations, truth.copy(), perceived)
        if self.cfg.perception == "camera":
            camera, frame = self.cameras[0], self.frames[0]
            obs.K, obs.width, obs.height = camera.K, camera.width, camera.height
            obs.camera_position, obs.camera_orientation = camera.eye.copy(), quaternion(camera.rotation)
            obs.depth = frame.depth
            arm = {self.arm.panda.body} if self.arm else set()
            obs.segmentation = segmentation_codes(
                frame.segmentation, self.sim.object_of, set(self.sim.table_ids), arm
            )
        self.observations += 1
        self.last = obs

    def observation(self, episode: int, step: int) -> SimObservation | None:
        """The observation of `step` (None when the state logged there was never observed)."""
        if self.last is None or self.last.step != step:
            return None
        self.last.episode = episode
        return self.last

    def execute(self, i: int, dest: np.ndarray, planning: float, parking: Scene | None = None) -> str:
        """Move object i to `dest` with the arm (or teleport it), settle; "" or the failure reason.

        `parking` (the believed scene) marks an intermediate move: where the arm cannot make it
        (refused before anything moved), it tries up to PARK_TRIES other poses that qualify as
        the expert's intermediate poses, in the expert's scan order (`self.placed` says which
        one it used), and only then the arm's tight fallback (pantry.sim.arm), at the chosen
        pose and then the others: it leaves a finger 1 mm for perception error. The labels and the
        goals stay the expert's; only the parking spot moves.
        """
        cost = self.stats.cost[-1]
        cost.planning = planning
        clock = time.perf_counter()
        self.placed = np.asarray(dest, float).copy()
        if self.arm is not None:
            if parking is None:
                result = self.arm.move(i, self.belief, dest)
            else:  # other spots with the usual grasps first, then all of them with the tight ones
                result = self.arm.move(i, self.belief, dest, USUAL)
                if result.reason in REFUSED:
                    others = self._parking(parking, i, self.placed)
                    tries = [(o, USUAL) for o in others] + [(o, TIGHT) for o in [self.placed.copy(), *others]]
                    for other, passes in tries:
                        retry = self.arm.move(i, self.belief, other, passes)
                        if retry.reason not in REFUSED:
                            result, self.placed = retry, other
                            break
            self.path = (result.hand_path, result.hand_orientation)
            self.stats.path_length += result.path_length
            self.stats.duration += result.duration
            reason = result.reason
        else:
            self.path = (np.zeros((0, 3)), np.zeros((0, 4)))
            before = self.sim.poses()
            self.sim.set_pose(i, dest)
            self.sim.settle()
            reason = judge(
                i, before, self.sim.poses(), self.sim.tilts(), np.asarray(dest, float), self.cfg.sim
            )
        cost.arm = time.perf_counter() - clock
        if not reason:
            self.belief[i] = self.placed
        elif not self.stats.failure:
            self.stats.failure = reason
        return reason

    def _parking(self, scene: Scene, i: int, chosen: np.ndarray) -> list[np.ndarray]:
        """Other intermediate poses of object i, in the expert's scan order, PARK_SPACING apart."""
        step = self.cfg.expert.grid_step
        grids = [staging_grid(scene, i, step)]
        if self.cfg.expert.intermediate == "nearest_free":
            near = table_grid(scene, i, step)
            grids.insert(0, near[np.argsort(np.linalg.norm(near - scene.pos[i, :2], axis=1), kind="stable")])
        out: list[np.ndarray] = []
        for grid in grids:
            for centre in grid[qualifying(scene, i, grid)]:
                tried = [chosen[:2], *(pose[:2] for pose in out)]
                if min(np.abs(centre - t).max() for t in tried) >= PARK_SPACING:
                    out.append(np.array([centre[0], centre[1], 0.0]))
                if len(out) == PARK_TRIES:
                    return out
        return out


def _on_supports(pos: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Heights put exactly on the table or on the top of the box under each footprint centre."""
    out = pos.copy()
    for i in np.argsort(pos[:, 2], kind="stable"):
        if out[i, 2] <= SNAP_TOL:
            out[i, 2] = 0.0
            continue
        tops = out[:, 2] + sizes[:, 2]
        under = (np.abs(out[:, :2] - out[i, :2]) <= sizes[:, :2] / 2).all(axis=1)
        under[i] = False
        candidates = np.flatnonzero(under & (np.abs(tops - out[i, 2]) <= SNAP_TOL))
        if len(candidates):
            out[i, 2] = tops[candidates[np.argmin(np.abs(tops[candidates] - out[i, 2]))]]
    return out


FAILURES = keys.SIM_FAILURES
REFUSED = (keys.SIM_COLLISION, keys.SIM_UNREACHABLE)  # planned and refused: nothing moved
