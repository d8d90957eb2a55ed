"""Pick-and-place with the simulated Panda, acting through physics: plan on the belief, drive, judge.

    arm = Arm(sim)                          # the rail-mounted Panda in the scene's client
    result = arm.move(i, believed, dest)    # MoveResult: ok, reason, path length, timings

The path is planned against what the robot believes (pantry.sim.planner: a planning
client of its own holding the perceived boxes), then driven: every joint (rail, arm,
fingers) is position-controlled (`setJointMotorControlArray`, POSITION_CONTROL, with the
next waypoint's velocity fed forward) and the simulator is stepped `control_steps` times
per waypoint, so the hand and a carried box push whatever they meet. Nothing is reset
along the way: the arm's joints, the box and everything else move only by physics.

The grasp holds by friction. At the grasp pose the fingers close under a position
target of zero with `FINGER_FORCE` per finger (the Franka's 70 N continuous, less):
the box is held between the pads only by friction (the pads' 1.0 on the box's `friction`,
multiplied, as Bullet combines them). Friction rather than a suction constraint: the
Franka is a parallel gripper, and every catalog box's narrower side (28 to 85 mm) fits
the widened stroke (`finger_stroke` per finger, see pantry.config.check_gripper), so
nothing needs a constraint that physics would not make. The robot knows only what its
joints tell it: fingers that closed to less than `HOLD_MIN` of the box's width found
nothing (`missed_grasp`: the box was not where it was believed), and a grip that later
closes so far, or is forced open past the box's width, has lost it (`dropped`). Release: the fingers open 0.5 mm above the
destination, then the arm rises and goes home, and everything settles for `settle_steps`.

The outcome is judged on the simulator's settled state (the per-move judge): failure
reasons (keys.SIM_FAILURES):

- `unreachable`: IK misses a waypoint, or the safe height is beyond the arm;
- `collision`: the planned path (arm, or the carried box) cuts into the believed scene:
  refused before anything moves, the world is left as is;
- `missed_grasp`: the fingers closed on nothing;
- `dropped`: the box left the grip on the way;
- `slipped`: the box settled more than `place_tol` from its destination;
- `unstable`: the placed box tipped over (tilt beyond `tilt_tol` of upright or of upside down);
- `disturbed k`: object k moved more than `disturb_tol` during the move.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pantry import keys
from pantry.config import FINGER_FORCE
from pantry.sim.bullet import p
from pantry.sim.panda import ARM_FORCE, RAIL_FORCE, Panda
from pantry.sim.planner import GRASP_LEG, RELEASE_LEG, MotionPlanner, Plan
from pantry.sim.scene import SimScene

POSITION_GAIN = 0.3  # of the joint error corrected per physics step (PyBullet's default 0.1 lags 2-3 cm)
ARRIVE_TOL = 0.001  # metres: the hand this close to the grasp or release pose has arrived
ARRIVE_STEPS = 240  # physics steps the arm may take to arrive there (half a second)
GRASP_STEPS = 120  # physics steps the fingers get to close on the box
RELEASE_STEPS = 60  # physics steps the fingers get to open
HOLD_MIN = 0.5  # fingers closed below this share of the box's width hold nothing
OPEN_SLACK = 0.01  # metres: fingers holding a box opened this much wider than it have let go
HOME_STEPS = 240  # physics steps the arm may take to come to rest at home
STRIDE = 2  # physics steps between joint targets along the path (a target per step costs 40 % more)
MIN_SPEED = 0.02  # m/s: the hand's speed at the very ends of a leg (it starts and stops there)


@dataclass
class MoveResult:
    """What one pick-and-place did."""

    ok: bool
    reason: str  # "" when ok, else one of keys.SIM_FAILURES ("disturbed k" names the object)
    path_length: float = 0.0  # metres the hand travelled
    duration: float = 0.0  # simulated seconds the arm moved (the settling after it aside)
    sim_steps: int = 0  # physics steps taken
    wall_time: float = 0.0  # seconds this process spent on it (planning + physics)
    place_error: float = float("nan")  # metres between the settled and the intended pose
    hand_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (m, 3) hand positions
    hand_orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (m, 4) xyzw


class Arm:
    """The Panda of a SimScene, driven through physics along paths planned on the belief."""

    def __init__(self, sim: SimScene) -> None:
        self.sim, self.cfg = sim, sim.cfg
        self.panda = Panda(sim.client, sim.cfg)
        self.planner = MotionPlanner(sim.cfg)
        self.home_hand, self.home = self.planner.home_hand, self.planner.home
        self.go_home()

    def close(self) -> None:
        self.planner.close()

    def go_home(self) -> None:
        """Put the arm home, at rest (an episode's start, before anything stands near it)."""
        self.panda.set_joints(self.home)

    def plan(self, i: int, believed: np.ndarray, dest: np.ndarray, passes=(False, True)) -> Plan:
        """The move's path, planned on the believed scene (pantry.sim.planner)."""
        believed = np.asarray(believed, float)
        self.planner.use(self.sim.table, self.sim.sizes, believed)
        return self.planner.plan(i, believed, np.asarray(dest, float), passes, self.panda.joints())

    # --- driving ----------------------------------------------------------------
    def _drive(self, q: np.ndarray, velocity: np.ndarray | None = None, fingers: float | None = None) -> None:
        """Position targets for every joint (fingers: per-finger target, default q's)."""
        panda, c = self.panda, self.sim.client
        velocity = np.zeros(len(q)) if velocity is None else velocity
        joints = [panda.rail, *panda.arm]
        p.setJointMotorControlArray(
            panda.body,
            joints,
            p.POSITION_CONTROL,
            targetPositions=[float(v) for v in q[:8]],
            targetVelocities=[float(v) for v in velocity[:8]],
            forces=[RAIL_FORCE] + [ARM_FORCE] * 7,
            positionGains=[POSITION_GAIN] * 8,
            velocityGains=[1.0] * 8,
            physicsClientId=c,
        )
        target = q[8:10] if fingers is None else (fingers, fingers)
        p.setJointMotorControlArray(
            panda.body,
            panda.fingers,
            p.POSITION_CONTROL,
            targetPositions=[float(v) for v in target],
            forces=[FINGER_FORCE] * 2,
            positionGains=[POSITION_GAIN] * 2,
            physicsClientId=c,
        )

    def _arrive(self, q: np.ndarray, hand: np.ndarray, fingers: float | None, steps: int) -> None:
        """Hold the targets `q` until the hand is within ARRIVE_TOL of `hand` (at most `steps`)."""
        self._drive(q, fingers=fingers)
        for _ in range(steps):
            if np.linalg.norm(self.panda.hand_pose()[0] - hand) <= ARRIVE_TOL:
                return
            self.sim.step()

    def _opening(self) -> float:
        """Metres between the finger pads, as the finger joints report it."""
        return float(self.panda.joints()[-2:].sum())

    def _holds(self, width: float) -> bool:
        """Whether the closed fingers still hold a box `width` across, as their joints tell:
        shut further (it slipped out) or forced open (the grip gave way), they do not."""
        return HOLD_MIN * width <= self._opening() <= width + OPEN_SLACK

    def _close(self, q: np.ndarray) -> float:
        """Close the fingers (target zero, FINGER_FORCE each) at joints q; the opening they stop at."""
        self._drive(q, fingers=0.0)
        last = self._opening()
        for k in range(GRASP_STEPS):
            self.sim.step()
            now = self._opening()
            if k > 10 and abs(now - last) < 1e-6:  # the pads have stopped: on the box, or shut
                break
            last = now
        return self._opening()

    def _open(self, q: np.ndarray, fingers: float) -> None:
        """Open each finger to `fingers` at joints q (at most RELEASE_STEPS)."""
        self._drive(q, fingers=fingers)
        for _ in range(RELEASE_STEPS):
            self.sim.step()
            if self._opening() >= 2 * fingers - 1e-3:
                break

    def timing(self, plan: Plan) -> np.ndarray:
        """Physics steps from each waypoint's predecessor to it (the first's: from the arm's joints).

        Along each leg the hand speeds up from rest and slows to rest at `acceleration`,
        at most at `speed` (`carry_speed` holding the box); no joint turns faster than
        `joint_speed` (a bridge between IK branches turns joints for little hand travel).
        """
        cfg = self.cfg
        points = plan.waypoints
        hands = np.array([self.home_hand, *(w.hand for w in points)])
        segment = np.linalg.norm(np.diff(hands, axis=0), axis=1)
        joints = np.array([self.planner.start, *plan.joints])
        turn = np.abs(np.diff(joints[:, :8], axis=0)).max(axis=1)
        legs = np.array([w.leg for w in points])
        speed = np.empty(len(points))
        k = 0
        while k < len(points):  # one leg at a time: consecutive waypoints on the same leg
            j = k + int(np.argmax(np.append(legs[k:] != legs[k], True)))
            carrying = points[k].carrying
            top = cfg.carry_speed if carrying else cfg.speed
            rate = cfg.carry_acceleration if carrying else cfg.acceleration
            done = np.cumsum(segment[k:j])
            mid = done - segment[k:j] / 2  # metres into the leg at the segment's middle
            room = np.minimum(mid, done[-1] - mid)  # to the nearer end of the leg
            speed[k:j] = np.minimum(top, np.sqrt(2 * rate * np.maximum(room, 0.0)))
            k = j
        seconds = np.maximum(segment / np.maximum(speed, MIN_SPEED), turn / cfg.joint_speed)
        return np.maximum(1, np.ceil(seconds / cfg.time_step)).astype(int)

    def follow(self, plan: Plan) -> str:
        """Drive the arm along `plan` through physics; "" or what its joints felt go wrong.

        The joint targets move linearly from waypoint to waypoint, one physics step at a
        time (`timing`), the velocity fed forward. The grasp closes at the end of the grasp
        leg and the release opens at the end of the release leg, each once the hand has
        arrived. `missed_grasp` and `dropped` come from the finger joints alone; the path is
        followed to its end either way (it is clear of the believed scene), so the arm
        comes home to let the camera look.
        """
        sim, dt = self.sim, self.cfg.time_step
        holding, failure = False, ""
        self.path, self.orientations = [], []
        qs, points = plan.joints, plan.waypoints
        steps = self.timing(plan)
        q0 = self.planner.start.copy()
        legs = [w.leg for w in points]  # a bridge between IK branches (-1) may interrupt a leg
        grasp = len(legs) - legs[::-1].index(GRASP_LEG)  # the first waypoint after the grasp pose
        release = len(legs) - legs[::-1].index(RELEASE_LEG)
        for k, q in enumerate(qs):
            if k == grasp:
                self._arrive(q0, points[k - 1].hand, points[k - 1].fingers, ARRIVE_STEPS)
                opening = self._close(q0)
                holding = True
                if opening < HOLD_MIN * plan.width:
                    failure = failure or keys.SIM_MISSED_GRASP
            if k == release:
                self._arrive(q0, points[k - 1].hand, 0.0, ARRIVE_STEPS)
                self._open(q0, points[k].fingers)
                holding = False
            # The fingers: squeezing while holding, else open as wide as the waypoint says (a
            # bridge's joints interpolate the fingers too, half shut if it follows the release).
            fingers = 0.0 if holding else points[k].fingers
            n, done = int(steps[k]), 0
            velocity = (q - q0) / (n * dt)
            for t in range(min(n, STRIDE), n + 1, STRIDE):  # a target every STRIDE steps, the last at q
                t = n if t + STRIDE > n else t
                self._drive(q0 + (t / n) * (q - q0), velocity, fingers)
                sim.step(t - done)
                done = t
            q0 = q
            if holding and not failure and not self._holds(plan.width):
                failure = keys.SIM_DROPPED
            hand_pos, hand_orn = self.panda.hand_pose()
            self.path.append(hand_pos)
            self.orientations.append(hand_orn)
        self._arrive(qs[-1], self.home_hand, points[-1].fingers, HOME_STEPS)  # the path ends at home
        return failure

    def move(
        self, i: int, believed: np.ndarray, dest: np.ndarray, passes: tuple[bool, ...] = (False, True)
    ) -> MoveResult:
        """Pick object i (where the robot believes it is) and place it at `dest`; settle; judge.

        `passes`: which grasp searches the plan makes (pantry.sim.planner); all by default.
        With perception error the real box stands off the planned grasp: the fingers meet
        it off centre, push it, or miss it, and the carried box may meet what the belief
        put elsewhere; physics decides, the settled world is judged.
        """
        sim, cfg = self.sim, self.cfg
        clock = time.perf_counter()
        steps0 = sim.steps
        before = sim.poses()
        dest = np.asarray(dest, float)
        plan = self.plan(i, believed, dest, passes)
        if plan.reason:
            return MoveResult(False, plan.reason, wall_time=time.perf_counter() - clock)
        hands = np.array([w.hand for w in plan.waypoints])
        length = float(np.linalg.norm(np.diff(np.vstack([self.home_hand, hands]), axis=0), axis=1).sum())
        failure = self.follow(plan)
        moved = (sim.steps - steps0) * cfg.time_step
        sim.settle()
        result = MoveResult(
            False,
            failure,
            length,
            moved,
            sim.steps - steps0,
            hand_path=np.array(self.path).reshape(-1, 3),
            hand_orientation=np.array(self.orientations).reshape(-1, 4),
        )
        after = sim.poses()
        result.place_error = float(np.linalg.norm(after[i] - dest))
        if not failure:
            result.reason = judge(i, before, after, sim.tilts(), dest, cfg)
        result.ok = not result.reason
        result.wall_time = time.perf_counter() - clock
        return result


def judge(i: int, before: np.ndarray, after: np.ndarray, tilts: np.ndarray, dest: np.ndarray, cfg) -> str:
    """ "" for a placement that held, else the failure reason (see the module docstring).

    A box upside down stands as steadily as upright (the bodies are uniform cuboids, and the
    verdict, pantry.sim.goal, folds the half turn alike): a box the arm had dropped, landed
    upside down and then put flat at its destination was judged `unstable` (tilt pi, n = 5,
    scene 0) and its episode spent a retry on a placement that held.
    """
    if min(tilts[i], np.pi - tilts[i]) > cfg.tilt_tol:
        return keys.SIM_UNSTABLE
    moved = np.abs(after - before).max(axis=1)
    moved[i] = 0.0
    disturbed = np.flatnonzero(moved > cfg.disturb_tol)
    if len(disturbed):
        return f"{keys.SIM_DISTURBED} {int(disturbed[0])}"
    if np.abs(after[i] - dest).max() > cfg.place_tol:
        return keys.SIM_SLIPPED
    return ""
