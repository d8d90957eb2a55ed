"""The rollout's world when it runs in the simulator: camera -> perception -> policy -> arm.

    world = SimWorld(cfg)             # cfg.perception: truth | camera; cfg.executor: teleport | arm
    state = world.reset(scene)        # the scene's bodies, settled; the robot's belief
    state = world.observe(state)      # what the policy sees this step
    reason = world.execute(i, dest)   # "" or a keys.SIM_FAILURES reason

The policy plans on the robot's belief, a pantry Scene. The robot starts knowing
only the catalog (the objects' sizes) and their goals: its first belief comes from
the camera. Each step perception (pantry.sim.perception; or the simulator's own
poses, with perception=truth) detects every object afresh; where the first view
misses one, the camera looks again from the second (`sim.camera.second_view`). The
belief of a seen object is its measurement, after a move too (the command only
says where to look for it first); an object not seen keeps its last measurement,
a remembered pose (the log's perceived pose is null there); one never seen leaves
nothing to plan on, and the episode ends `not_found`. The planner is handed
`pantry.sim.belief.plan_view` of the belief: heights on supports, an object
measured within `sim.accept_tol` of its goal read as at it, flush neighbours
apart. The episode's success is the settled simulator's verdict (`finish`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pantry import keys
from pantry.config import RolloutConfig, check_gripper
from pantry.errors import PantryError
from pantry.expert.intermediate import qualifying, staging_grid, table_grid
from pantry.sim.arm import Arm, judge
from pantry.sim.belief import plan_view
from pantry.sim.camera import Camera
from pantry.sim.goal import GoalVerdict, judge_goal, signed_yaws
from pantry.sim.loop_log import SimObservation, quaternion, segmentation_codes
from pantry.sim.perception import perceive
from pantry.sim.planner import clear_of_neighbours
from pantry.sim.scene import SimScene
from pantry.sim.stability import stands
from pantry.world import Scene, move_violation

PARK_TRIES = 8  # other qualifying intermediate poses the arm tries when it cannot make the chosen one
PARK_SPACING = 0.03  # metres between the intermediate poses tried (the grid's neighbours fail alike)
USUAL, TIGHT = (False,), (True,)  # Arm.move's grasp searches: the usual one, the tight fallback alone
STABLE_MARGIN = 0.003  # metres: scenes whose stacks' centres of mass come closer to an edge are skipped


@dataclass
class StepCost:
    """Seconds per part of one step (wall), and the step's CPU time."""

    render: float = 0.0
    perception: float = 0.0
    planning: float = 0.0
    arm: float = 0.0
    # The process's CPU seconds from the look to the end of the move (the policy's choice between
    # them included): the step's own cost, which the wall times above are not under other load.
    cpu: float = 0.0


@dataclass
class SimStats:
    """What an episode in the simulator measured, beside the rollout's own counts."""

    failure: str = ""  # "" or the reason of the failed move that ended the episode
    move_failures: list[str] = field(default_factory=list)  # every failed move's reason, in order
    retries: int = 0  # failed moves followed by a fresh look and a new plan
    sim_time: float = 0.0  # seconds of simulated physics this episode
    pose_errors: list[float] = field(default_factory=list)  # metres, per seen object per step
    yaw_errors: list[float] = field(default_factory=list)  # radians, per seen object per step
    missed: int = 0  # object-steps perception did not see
    drift: float = 0.0  # metres: the largest gap between the settled world and the planner's state
    path_length: float = 0.0  # metres the hand travelled
    duration: float = 0.0  # simulated seconds the arm moved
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
        if cfg.executor == "arm":  # the world may be a run's, not the one the config was checked with
            try:
                check_gripper(cfg.sim, cfg.world.objects)
            except ValueError as error:
                raise PantryError(str(error)) from None
        self.sim = SimScene(cfg.sim)
        self.arm = Arm(self.sim) if cfg.executor == "arm" else None
        # The second view (the camera moved to the mirrored pose) looks for what the first missed.
        self.cameras = [Camera(cfg.sim.camera)]
        if cfg.sim.camera.second_view:
            self.cameras.append(Camera(cfg.sim.camera, mirrored=True))
        if cfg.perception == "camera":
            for k, camera in enumerate(self.cameras):
                _check_view(camera, cfg, "sim.camera" if k == 0 else "sim.camera's second view")
        self.background = set()
        self.rng = np.random.default_rng(0)
        self.belief = np.zeros((0, 3))  # (n, 3) the last measurement of each object; NaN: never seen
        self.prior = np.zeros((0, 3))  # where perception looks for each object first (identity ties)
        self.lost = np.zeros(0, dtype=int)  # objects never seen this episode: nothing to plan on
        self.uncertainty = np.zeros(0)  # (n,) metres each belief's measurement cannot tell (perception)
        self.stats = SimStats()
        self.frames: list = []
        self.observations = 0  # observe() calls this episode: observation k is of step k
        # Whether the latest move failed: the state the policy then goes on from is the one before
        # it, so its gap to the settled world is the failure's (counted), not drift (SimStats.drift).
        self.failed = False
        self.last: SimObservation | None = None  # the latest, for the log
        self.path = (np.zeros((0, 3)), np.zeros((0, 4)))  # the hand's path in the latest move
        self.placed: np.ndarray | None = None  # where the latest move put its object
        self.steps0 = 0  # the physics step the episode started at

    def close(self) -> None:
        if self.arm is not None:
            self.arm.close()
        self.sim.close()

    def reset(self, scene: Scene, seed: list[int]) -> None:
        self.sim.load(scene)
        self.background = set(self.sim.table_ids) | ({self.arm.panda.body} if self.arm else set())
        if self.arm is not None:
            self.arm.go_home()
        self.sim.settle()
        self.steps0 = self.sim.steps  # the episode's simulated time counts from here
        self.rng = np.random.default_rng(seed)
        self.belief = np.full((scene.n, 3), np.nan)  # nothing known until the camera looks
        self.prior = self.belief.copy()
        self.uncertainty = np.zeros(scene.n)  # metres: what each belief's measurement cannot tell
        self.lost = np.zeros(0, dtype=int)
        self.stats = SimStats()
        self.observations = 0
        self.last = None
        self.failed = False

    def observe(self, state: Scene) -> Scene:
        """The robot's belief now (see the module docstring); records pose error and drift."""
        cost = StepCost()
        self.stats.cost.append(cost)
        self._cpu_clock = time.process_time()
        truth = self.sim.poses()
        if not self.failed:  # after a failed move the planner's state is not where anything was put
            self.stats.drift = max(self.stats.drift, float(np.abs(truth - state.pos).max()))
        self.failed = False
        yaw = np.zeros(state.n)
        if self.cfg.perception == "camera":
            estimate = self._look(state.sizes, cost)
            measured, seen, yaw = estimate.pos, estimate.seen, estimate.yaw
            uncertainty = estimate.uncertainty
        else:
            measured, seen = truth, np.ones(state.n, dtype=bool)
            uncertainty = np.zeros(state.n)
        # Look-alikes are one to the robot: the simulator's names for their bodies follow the robot's.
        self.sim.follow(np.where(seen[:, None], measured, self.belief))
        truth = self.sim.poses()
        if self.cfg.perception == "camera":
            self.stats.pose_errors += np.linalg.norm(measured[seen] - truth[seen], axis=1).tolist()
            offsets = yaw[seen] - signed_yaws(self.sim)[seen]
            self.stats.yaw_errors += np.abs((offsets + np.pi / 4) % (np.pi / 2) - np.pi / 4).tolist()
            self.stats.missed += int((~seen).sum())
        self._record(state.n, truth, measured, seen)
        # Seen: the measurement. Not seen: where it was last measured, a remembered pose; never seen:
        # unknown, and the episode cannot be planned (SimWorld.lost).
        self.belief[seen] = measured[seen]
        self.uncertainty[seen] = uncertainty[seen]
        self.lost = np.flatnonzero(np.isnan(self.belief).any(axis=1))
        self.prior = self.belief.copy()
        cost.cpu = time.process_time() - self._cpu_clock  # a last look, with no move after it
        out = state.copy()
        if len(self.lost):
            if not self.stats.failure:
                self.stats.failure = keys.SIM_NOT_FOUND
            return out
        sim = self.cfg.sim
        out.pos = plan_view(
            self.belief, state.sizes, state.goal, state.table, sim.accept_tol, self.uncertainty, sim.goal_tol
        )
        return out

    def _look(self, sizes: np.ndarray, cost: StepCost):
        """Every object detected afresh from the first view; any not found looked for from the second."""
        self.frames = [self.cameras[0].render(self.sim.client, self.rng)]
        estimate = perceive(self.frames, self.cameras[:1], self.background, sizes, self.prior)
        cost.perception += estimate.time
        if not estimate.seen.all() and len(self.cameras) > 1:
            frame = self.cameras[1].render(self.sim.client, self.rng)
            again = perceive([frame], self.cameras[1:], self.background, sizes, self.prior)
            cost.perception += again.time
            self.frames.append(frame)
            found = again.seen & ~estimate.seen
            estimate.pos[found], estimate.yaw[found] = again.pos[found], again.yaw[found]
            estimate.uncertainty[found] = again.uncertainty[found]
            estimate.seen = estimate.seen | found
        cost.render = sum(f.render_time for f in self.frames)
        return estimate

    def finish(self, state: Scene) -> bool:
        """The episode's verdict: settle the simulator and judge every body against its goal.

        `state` is the robot's belief at the end; its verdict is kept beside the simulator's
        (SimStats.belief_solved, .verdict). The returned success is the simulator's alone, so a
        success the simulator contradicts cannot be reported.
        """
        self.sim.settle()
        self.stats.belief_solved = not len(self.lost) and bool(state.solved())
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
            obs.depth, obs.rgb = frame.depth, frame.rgb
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
        one it used), and only then the tight fallback (pantry.sim.planner), at the chosen
        pose and then the others: it leaves a finger 1 mm for perception error. The labels and the
        goals stay the expert's; only the parking spot moves.
        """
        cost = self.stats.cost[-1]
        cost.planning = planning
        clock = time.perf_counter()
        self.placed = np.asarray(dest, float).copy()
        if self.arm is not None and not np.isfinite(self.belief[i]).all():
            self.path = (np.zeros((0, 3)), np.zeros((0, 4)))
            reason = keys.SIM_NOT_FOUND  # nothing to reach for: look again
        elif self.arm is not None:
            self.placed = self._clear(i, self.placed)
            if parking is None:
                result = self.arm.move(i, self.belief, self.placed)
            else:  # other spots with the usual grasps first, then all of them with the tight ones
                result = self.arm.move(i, self.belief, self.placed, USUAL)
                if result.reason in REFUSED:
                    others = [self._clear(i, o) for o in self._parking(parking, i, self.placed)]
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
        cost.cpu = time.process_time() - self._cpu_clock
        self.stats.sim_time = (self.sim.steps - self.steps0) * self.cfg.sim.time_step
        if not reason:  # the next look measures where it is; the command only says where to look first
            self.prior[i] = self.placed
        else:
            self.stats.move_failures.append(reason)
            self.failed = True
        return reason

    def _clear(self, i: int, dest: np.ndarray) -> np.ndarray:
        """`dest`, or where it stands PLACE_GAP clear of a flush neighbour when that is legal too
        (pantry.sim.planner.clear_of_neighbours): the arm cannot lower a box flush along another."""
        moved = clear_of_neighbours(self.sim.sizes, self.belief, i, dest)
        if np.array_equal(moved, dest):
            return dest
        n = len(self.sim.sizes)
        believed = Scene([""] * n, self.sim.sizes, self.belief, self.belief, self.sim.table)
        return moved if move_violation(believed, i, moved) is None else dest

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


VIEW_GRID = 21  # points per side of the table top sampled to check that a camera sees it


def _check_view(camera: Camera, cfg: RolloutConfig, name: str) -> None:
    """A one-line error for a camera that sees none of the table top (work area and strip)."""
    w = cfg.world
    xs = np.linspace(0.0, w.width, VIEW_GRID)
    ys = np.linspace(0.0, w.depth + w.staging_depth, VIEW_GRID)
    grid = np.array([[x, y, 0.0] for x in xs for y in ys])
    if not camera.sees(grid).any():
        raise PantryError(
            f"{name} sees no part of the table (eye {camera.eye.round(3).tolist()}, target "
            f"{camera.target.round(3).tolist()}, fov_y {cfg.sim.camera.fov_y} deg, near {cfg.sim.camera.near} m, "
            f"far {cfg.sim.camera.far} m): perception would find nothing; point it at the table"
        )


FAILURES = keys.SIM_FAILURES
REFUSED = (keys.SIM_COLLISION, keys.SIM_UNREACHABLE)  # planned and refused: nothing moved
