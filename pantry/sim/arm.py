"""Pick-and-place with the simulated Panda: plan a path, check it, execute it with physics.

    arm = Arm(sim)                          # the rail-mounted Panda in the scene's client
    result = arm.move(i, believed, dest)    # MoveResult: ok, reason, path length, timings

One move: from home (rail beside the table, hand high) rise to a safe height,
travel above the object, descend, close the fingers, lift, transport, descend,
release, rise, and go home. The safe height clears everything standing, the
carried box included, by `clearance`. Joint targets come from PyBullet's IK at
waypoints `waypoint_spacing` apart; the motors track them by position control
while the physics steps.

The grasp: the fingers close across the object's narrower side; once both
fingers touch it a fixed constraint joins it to the hand (friction alone lets a
0.8 kg box slide out of PyBullet's point contacts at speed). Release removes the
constraint and opens the fingers, 2 mm above the destination.

The arm works from what the robot believes (`believed`: perceived poses), so a
perception error becomes an off-centre grasp and a misplaced box; the outcome is
judged from the simulator's settled state. Failure reasons (keys.SIM_FAILURES):

- `unreachable`: IK misses a waypoint, or the safe height is beyond the arm;
- `collision`: the planned path (arm, or the carried box) cuts into another
  object, checked kinematically before anything moves: the world is left as is;
- `slipped`: the fingers found nothing to hold, or the box settled more than
  `place_tol` from its destination;
- `unstable`: the placed box tipped over (tilt beyond `tilt_tol`);
- `disturbed k`: object k moved more than `disturb_tol` during the move.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from pantry import keys
from pantry.sim.panda import PARK_X, Panda
from pantry.sim.scene import SimScene

HOME_Z = 0.9  # hand height at home and the highest safe height the arm reaches everywhere
RELEASE_DROP = 0.002  # release the box this far above its destination
FINGER_MARGIN = 0.008  # open each finger this much wider than the box's half-width
TOUCH_STEPS = 120  # physics steps the fingers get to close on a box
CONTACT_TOL = 5e-4  # metres of penetration a path may show before it counts as a collision
FINGERTIP_BELOW_HAND = 0.012  # the fingertips reach this far below the hand's grasp point
IK_MISS = 0.003
LAG_TOL = 0.03  # metres the hand may trail its waypoint before the motion waits for it
LAG_STEPS = 480
BRANCH_JUMP = 0.5  # radians in one waypoint: the IK switched to another branch
BRIDGE_STEP = 0.1  # radians per step of the joint-space move across a branch switch  # metres: a waypoint missed by more is unreachable


@dataclass
class MoveResult:
    """What one pick-and-place did."""

    ok: bool
    reason: str  # "" when ok, else one of keys.SIM_FAILURES ("disturbed k" names the object)
    path_length: float = 0.0  # metres the hand travelled
    duration: float = 0.0  # seconds at the configured hand speed
    sim_steps: int = 0  # physics steps taken
    wall_time: float = 0.0  # seconds this process spent on it (planning + physics)
    place_error: float = float("nan")  # metres between the settled and the intended pose
    hand_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (m, 3) hand positions


@dataclass
class Waypoint:
    hand: np.ndarray  # (3,) hand target
    fingers: float  # per-finger opening
    carrying: bool


class Arm:
    """The Panda of a SimScene, with the planning and execution of moves."""

    def __init__(self, sim: SimScene) -> None:
        self.sim, self.cfg = sim, sim.cfg
        self.panda = Panda(sim.client, sim.cfg)
        self.home_hand = np.array([PARK_X, sim.cfg.rail_y, HOME_Z])
        self.home, miss = self.panda.reach(self.home_hand, None, sim.cfg.finger_stroke)
        assert miss < IK_MISS, f"the home pose is out of reach ({miss:.4f} m)"
        # Home on the branch that the paths out of it continue on (see Panda.reach).
        below = self.home_hand - np.array([0.0, 0.0, sim.cfg.waypoint_spacing])
        near, _ = self.panda.reach(below, self.home, sim.cfg.finger_stroke)
        self.home, _ = self.panda.solve(self.home_hand, near, sim.cfg.finger_stroke)
        self.branch_switches = 0  # jumps between IK branches, crossed by teleporting the empty arm
        self.go_home()

    def go_home(self) -> None:
        """Teleport the arm home (an episode's start): out of the camera's view."""
        self.panda.set_joints(self.home)

    # --- planning ---------------------------------------------------------------
    def _grasp_height(self, i: int, pose: np.ndarray) -> float:
        depth = min(self.cfg.grasp_depth, self.sim.sizes[i, 2] / 2)
        return float(pose[2] + self.sim.sizes[i, 2] - depth)

    def _waypoints(
        self, i: int, start: np.ndarray, dest: np.ndarray, across_x: bool, safe: float
    ) -> list[Waypoint]:
        size = self.sim.sizes[i]
        width = size[0] if across_x else size[1]
        open_ = min(self.cfg.finger_stroke, width / 2 + FINGER_MARGIN)
        hold = width / 2
        pick = np.array([start[0], start[1], self._grasp_height(i, start)])
        place = np.array([dest[0], dest[1], self._grasp_height(i, dest) + RELEASE_DROP])
        home = self.home_hand
        legs = [  # (from, to, fingers, carrying)
            (home, [home[0], home[1], safe], open_, False),
            ([home[0], home[1], safe], [pick[0], pick[1], safe], open_, False),
            ([pick[0], pick[1], safe], pick, open_, False),
            (pick, [pick[0], pick[1], safe], hold, True),
            ([pick[0], pick[1], safe], [place[0], place[1], safe], hold, True),
            ([place[0], place[1], safe], place, hold, True),
            (place, [place[0], place[1], safe], open_, False),
            ([place[0], place[1], safe], [home[0], home[1], safe], open_, False),
            ([home[0], home[1], safe], home, open_, False),
        ]
        out: list[Waypoint] = []
        for a, b, fingers, carrying in legs:
            a, b = np.asarray(a, float), np.asarray(b, float)
            count = max(1, int(np.ceil(np.linalg.norm(b - a) / self.cfg.waypoint_spacing)))
            for t in np.arange(1, count + 1) / count:
                out.append(Waypoint(a + t * (b - a), fingers, carrying))
        return out

    def _collides(self, bodies: list[int], others: list[int]) -> int | None:
        """The first of `others` that any of `bodies` penetrates now (kinematic check), else None."""
        c = self.sim.client
        for body in bodies:
            for other in others:
                for point in p.getClosestPoints(body, other, 0.0, physicsClientId=c):
                    if point[8] < -CONTACT_TOL:
                        return other
        return None

    def plan(
        self, i: int, believed: np.ndarray, dest: np.ndarray
    ) -> tuple[list[np.ndarray], list[Waypoint], str]:
        """Joint targets for the move, its waypoints, and "" or the reason it is refused."""
        sim, cfg = self.sim, self.cfg
        tops = believed[:, 2] + sim.sizes[:, 2]
        others = [k for k in range(len(believed)) if k != i]
        highest = max([0.0, *tops[others]])
        carried_below = sim.sizes[i, 2] - min(cfg.grasp_depth, sim.sizes[i, 2] / 2)
        safe = max(highest + carried_below, highest + FINGERTIP_BELOW_HAND) + cfg.clearance
        if safe > HOME_Z:
            return [], [], "unreachable"
        start = believed[i]
        offset = sim._centre(i, start) - np.array([start[0], start[1], self._grasp_height(i, start)])
        state = p.saveState(physicsClientId=sim.client)
        try:
            size = sim.sizes[i]
            axes = [size[0] < size[1], size[0] >= size[1]]  # the narrower side first
            reason = "unreachable"
            for across_x in axes:
                width = size[0] if across_x else size[1]
                if width / 2 + 1e-3 > cfg.finger_stroke:
                    continue
                plan, reason = self._check(i, start, dest, across_x, safe, offset, others)
                if not reason:
                    return plan[0], plan[1], ""
            return [], [], reason
        finally:
            p.restoreState(state, physicsClientId=sim.client)
            p.removeState(state, physicsClientId=sim.client)

    def _config_collides(
        self, q, w: Waypoint, i: int, offset: np.ndarray, obstacles: list[int], low: float
    ) -> bool:
        """Whether the arm at joints `q` (and the box it carries at w) cuts into an obstacle."""
        sim = self.sim
        self.panda.place(q)
        hand = self.panda.hand_pose()[0]
        if w.carrying:  # the carried box's bottom face
            bottom = hand[2] + offset[2] - sim.sizes[i, 2] / 2
        else:
            bottom = hand[2] - FINGERTIP_BELOW_HAND
        lowest_arm = hand[2]  # the hanging arm is never below its hand
        if bottom > low and lowest_arm > low:  # above everything: nothing to hit
            return False
        bodies = [self.panda.body]
        if w.carrying:
            sim.set_pose(i, hand + offset - np.array([0, 0, sim.sizes[i, 2] / 2]))
            bodies.append(sim.body_ids[i])
        return self._collides(bodies, obstacles) is not None

    def _bridge(
        self, q0, q1, w: Waypoint, i, offset, obstacles, low
    ) -> list[tuple[np.ndarray, Waypoint]] | None:
        """Joint-space steps from q0 to q1 (an IK branch switch), or None if one collides."""
        count = int(np.ceil(np.abs(q1[:8] - q0[:8]).max() / BRIDGE_STEP))
        out = []
        for t in np.arange(1, count) / count:
            q = q0 + t * (q1 - q0)
            if self._config_collides(q, w, i, offset, obstacles, low):
                return None
            out.append((q, Waypoint(self.panda.hand_pose()[0], w.fingers, w.carrying)))
        return out

    def _check(self, i, start, dest, across_x, safe, offset, others):
        sim = self.sim
        points = self._waypoints(i, start, dest, across_x, safe)
        obstacles = [sim.body_ids[k] for k in others] + sim.table_ids
        low_tops = sim.poses()[:, 2] + sim.sizes[:, 2]
        low = max([0.0, *low_tops[others]]) + 0.01
        q, previous = self.home.copy(), self.home_hand
        qs, planned = [], []
        reason = ""
        for w in points:
            # The rail follows the hand: it keeps the seed's offset between rail and hand.
            rail = q[0] + w.hand[0] - previous[0]
            seeded, miss = self.panda.reach(w.hand, q, w.fingers, across_x, rail)
            previous = w.hand
            candidates = [seeded] if miss <= IK_MISS else self.panda.branches(w.hand, w.fingers, across_x)
            chosen = None
            for k, candidate in enumerate(candidates):
                if self._config_collides(candidate, w, i, offset, obstacles, low):
                    reason = keys.SIM_COLLISION
                    if k == len(candidates) - 1 and k == 0:  # plan around: the other IK branches
                        candidates += self.panda.branches(w.hand, w.fingers, across_x)
                    continue
                bridge = []
                if np.abs(candidate[:8] - q[:8]).max() > BRANCH_JUMP:
                    bridge = self._bridge(q, candidate, w, i, offset, obstacles, low)
                    if bridge is None:
                        reason = keys.SIM_COLLISION
                        if k == len(candidates) - 1 and k == 0:
                            candidates += self.panda.branches(w.hand, w.fingers, across_x)
                        continue
                chosen = candidate
                for bq, bw in bridge:
                    qs.append(bq)
                    planned.append(bw)
                break
            if chosen is None:
                return None, reason or keys.SIM_UNREACHABLE
            q = chosen
            qs.append(q.copy())
            planned.append(w)
        return (qs, planned), ""

    # --- execution --------------------------------------------------------------
    def _both_fingers_touch(self, body: int) -> bool:
        c = self.sim.client
        return all(
            p.getContactPoints(self.panda.body, body, linkIndexA=link, physicsClientId=c)
            for link in self.panda.finger_links
        )

    def _reach(self, hand: np.ndarray, tol: float = 0.002, max_steps: int = 240) -> None:
        """Step until the hand is within `tol` of `hand` (the motors lag the waypoints)."""
        for _ in range(max_steps // 4):
            if np.linalg.norm(self.panda.hand_pose()[0] - hand) < tol:
                return
            self.sim.step(4)

    def move(self, i: int, believed: np.ndarray, dest: np.ndarray) -> MoveResult:
        """Pick object i (where the robot believes it is) and place it at `dest`; settle; judge."""
        sim, cfg = self.sim, self.cfg
        clock = time.perf_counter()
        steps0 = sim.steps
        before = sim.poses()
        qs, points, reason = self.plan(i, np.asarray(believed, float), np.asarray(dest, float))
        if reason:
            return MoveResult(False, reason, wall_time=time.perf_counter() - clock)
        hands = np.array([w.hand for w in points])
        length = float(np.linalg.norm(np.diff(np.vstack([self.home_hand, hands]), axis=0), axis=1).sum())
        body = sim.body_ids[i]
        constraint = None
        path = []
        failure = ""
        for k, (q, w) in enumerate(zip(qs, points)):
            if w.carrying and constraint is None:  # at the grasp: close until both fingers touch
                self._reach(points[k - 1].hand)
                self.panda.drive(np.concatenate([qs[k - 1][:8], [0.0, 0.0]]))
                for _ in range(TOUCH_STEPS // 4):
                    sim.step(4)
                    if self._both_fingers_touch(body):
                        break
                if not self._both_fingers_touch(body):
                    failure = "slipped"
                    break
                hand_pos, hand_orn = self.panda.hand_pose()
                obj_pos, obj_orn = p.getBasePositionAndOrientation(body, physicsClientId=sim.client)
                inv_pos, inv_orn = p.invertTransform(hand_pos.tolist(), hand_orn.tolist())
                rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, obj_pos, obj_orn)
                constraint = p.createConstraint(
                    self.panda.body,
                    self.panda.hand,
                    body,
                    -1,
                    p.JOINT_FIXED,
                    [0, 0, 0],
                    rel_pos,
                    [0, 0, 0],
                    rel_orn,
                    physicsClientId=sim.client,
                )
                p.changeConstraint(constraint, maxForce=1000, physicsClientId=sim.client)
            if not w.carrying and constraint is not None:  # at the release
                self._reach(points[k - 1].hand)
                p.removeConstraint(constraint, physicsClientId=sim.client)
                constraint = None
                self.panda.drive(np.concatenate([qs[k - 1][:8], [w.fingers, w.fingers]]))
                sim.step(24)
            q = q.copy()
            if w.carrying:
                q[8:10] = 0.0  # keep squeezing
            previous = qs[k - 1] if k else self.home
            if np.abs(q[:8] - previous[:8]).max() > BRANCH_JUMP:
                # The IK switched branch: the joints would swing through the scene. With empty
                # fingers the arm is teleported across (counted); holding a box it cannot be.
                if w.carrying:
                    failure = keys.SIM_UNREACHABLE
                    break
                self.panda.set_joints(q)
                self.branch_switches += 1
            self.panda.drive(q)
            sim.step(cfg.control_steps)
            # A waypoint where the IK switched branch makes the joints swing: wait for them.
            self._reach(w.hand, tol=LAG_TOL, max_steps=LAG_STEPS)
            path.append(self.panda.hand_pose()[0])
        if constraint is not None:
            p.removeConstraint(constraint, physicsClientId=sim.client)
        self.go_home()
        sim.settle()
        result = MoveResult(
            False,
            failure,
            length,
            length / cfg.speed,
            sim.steps - steps0,
            hand_path=np.array(path).reshape(-1, 3),
        )
        after = sim.poses()
        result.place_error = float(np.linalg.norm(after[i] - dest))
        if not failure:
            result.reason = judge(i, before, after, sim.tilts(), np.asarray(dest, float), cfg)
        result.ok = not result.reason
        result.wall_time = time.perf_counter() - clock
        return result


def judge(i: int, before: np.ndarray, after: np.ndarray, tilts: np.ndarray, dest: np.ndarray, cfg) -> str:
    """ "" for a placement that held, else the failure reason (see the module docstring)."""
    if tilts[i] > cfg.tilt_tol:
        return keys.SIM_UNSTABLE
    moved = np.abs(after - before).max(axis=1)
    moved[i] = 0.0
    disturbed = np.flatnonzero(moved > cfg.disturb_tol)
    if len(disturbed):
        return f"{keys.SIM_DISTURBED} {int(disturbed[0])}"
    if np.abs(after[i] - dest).max() > cfg.place_tol:
        return keys.SIM_SLIPPED
    return ""
