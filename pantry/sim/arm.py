"""Pick-and-place with the simulated Panda: plan a collision-checked path, follow it, settle.

    arm = Arm(sim)                          # the rail-mounted Panda in the scene's client
    result = arm.move(i, believed, dest)    # MoveResult: ok, reason, path length, timings

One move: from home (rail beside the table, hand high) rise to a safe height,
travel above the object, descend, close the fingers, lift, transport, descend,
release, rise, and go home. The safe height clears everything standing, the
carried box included, by `clearance`. Joint targets come from PyBullet's IK at
waypoints `waypoint_spacing` apart, every one checked for penetration.

The arm follows that path kinematically (joints set waypoint by waypoint): what
was checked is what runs, and nothing is stepped while it moves. Driving the
motors with physics let the joints lag and swing off the checked path into the
scene (most `disturbed` and `slipped` failures before), and cost 3 s a move.
Physics governs what matters to the outcome: the released box, and everything
it may knock, settle for `settle_steps`.

The grasp: each finger closes until it touches the box (PyBullet's closest
points), and the box is then held rigidly (a fixed grasp once both fingers touch);
a finger that finds nothing is `slipped`. The fingers close across the narrower
side first; each closing axis is tried at both wrist turns (the Franka's wrist is
lopsided), then with a shallow grasp (`SHALLOW_GRASP` below the top) that lifts
the wrist over a tall neighbour. Where all of these are refused, all of them once
more "tight": the fingers open only `TIGHT_MARGIN` wider than the box (not
`FINGER_MARGIN`), for a neighbour a finger's thickness away, and the descents to
the grasp and the release are planned from the bottom up, so that a switch of
IK branch happens above everything rather than beside a neighbour. Release opens
the fingers 0.5 mm above the destination (a 2 mm drop tips a box 3 mm inside its
carrier's edge).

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
RELEASE_DROP = 0.0005  # metres above its destination where the box is let go
FINGER_MARGIN = 0.008  # open each finger this much wider than the box's half-width
# The fallback (see Arm.plan) for a neighbour closer than the finger (about 18 mm thick at the pad,
# 28 mm at its root) plus FINGER_MARGIN, e.g. a goal beside a box that has not moved yet: each
# finger opens only this much wider than the box, on the way down to it and to let go of it.
TIGHT_MARGIN = 0.001
SHALLOW_GRASP = 0.008  # metres below the top: the fallback grasp (the finger pads are about 18 mm tall)
FINGER_HALF_WIDTH = 0.012  # metres: half the finger pad's width along the box's face
SHIFT_MIN = 0.01  # a face shorter than the pad plus twice this is gripped at its middle only
TOUCH_TOL = 1e-3  # metres: a finger this close to the box touches it
CONTACT_TOL = 5e-4  # metres of penetration a path may show before it counts as a collision
# The held box may overlap a neighbour more: the world lets boxes stand flush, and the settled
# simulator's poses are a fraction of a millimetre off the world's, so a box put down against a
# neighbour overlaps it by that much (the settling pushes them apart, far below disturb_tol).
HELD_CONTACT_TOL = 2e-3
FINGERTIP_BELOW_HAND = 0.012  # the fingertips reach this far below the hand's grasp point
IK_MISS = 0.003  # metres: a waypoint missed by more is unreachable
BRANCH_JUMP = 0.5  # radians in one waypoint: the IK switched to another branch
BRIDGE_STEP = 0.1  # radians per step of the joint-space move across a branch switch
DESCENTS = (2, 5)  # the legs of a move (Arm._waypoints) that go down to the grasp and to the release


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
    hand_orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # (m, 4) xyzw


@dataclass
class Waypoint:
    hand: np.ndarray  # (3,) hand target
    fingers: float  # per-finger opening
    carrying: bool
    leg: int = -1  # which leg of the move (Arm._waypoints) it is on; -1: a bridge between IK branches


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
        self.go_home()

    def go_home(self) -> None:
        """Teleport the arm home (an episode's start): out of the camera's view."""
        self.panda.set_joints(self.home)

    # --- planning ---------------------------------------------------------------
    def _grasp_height(self, i: int, pose: np.ndarray, depth: float) -> float:
        depth = min(depth, self.sim.sizes[i, 2] / 2)
        return float(pose[2] + self.sim.sizes[i, 2] - depth)

    def _waypoints(
        self,
        i: int,
        start: np.ndarray,
        dest: np.ndarray,
        quarter: int,
        safe: float,
        depth: float,
        shift: np.ndarray,
        margin: float = FINGER_MARGIN,
    ) -> list[Waypoint]:
        """The hand's path, leg by leg: home, the grasp, the release, home; the fingers open
        `margin` wider than the box on either side of the grasp and the release."""
        size = self.sim.sizes[i]
        width = size[int(quarter % 2 == 0)]  # even quarters close along y: across the y extent
        open_ = min(self.cfg.finger_stroke, width / 2 + margin)
        hold = width / 2
        pick = np.array([*(start[:2] + shift), self._grasp_height(i, start, depth)])
        place = np.array([*(dest[:2] + shift), self._grasp_height(i, dest, depth) + RELEASE_DROP])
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
        for leg, (a, b, fingers, carrying) in enumerate(legs):
            a, b = np.asarray(a, float), np.asarray(b, float)
            count = max(1, int(np.ceil(np.linalg.norm(b - a) / self.cfg.waypoint_spacing)))
            for t in np.arange(1, count + 1) / count:
                out.append(Waypoint(a + t * (b - a), fingers, carrying, leg))
        return out

    def _collides(self, bodies: list[int], others: list[int]) -> int | None:
        """The first of `others` that any of `bodies` penetrates now (kinematic check), else None.

        The arm may penetrate CONTACT_TOL, a held box (any body but the arm) HELD_CONTACT_TOL.
        """
        c = self.sim.client
        for body in bodies:
            tol = CONTACT_TOL if body == self.panda.body else HELD_CONTACT_TOL
            for other in others:
                for point in p.getClosestPoints(body, other, 0.0, physicsClientId=c):
                    if point[8] < -tol:
                        return other
        return None

    def plan(
        self, i: int, believed: np.ndarray, dest: np.ndarray, passes: tuple[bool, ...] = (False, True)
    ) -> tuple[list[np.ndarray], list[Waypoint], str]:
        """Joint targets for the move, its waypoints, and "" or the reason it is refused.

        `passes`: the searches to make, in order: the usual one (False), the tight fallback (True).
        """
        sim, cfg = self.sim, self.cfg
        tops = believed[:, 2] + sim.sizes[:, 2]
        others = [k for k in range(len(believed)) if k != i]
        highest = max([0.0, *tops[others]])
        depths = (cfg.grasp_depth, min(cfg.grasp_depth, SHALLOW_GRASP))
        carried_below = sim.sizes[i, 2] - min(min(depths), sim.sizes[i, 2] / 2)  # the lowest it hangs
        safe = max(highest + carried_below, highest + FINGERTIP_BELOW_HAND) + cfg.clearance
        if safe > HOME_Z:
            return [], [], "unreachable"
        start = believed[i]
        state = p.saveState(physicsClientId=sim.client)
        try:
            size = sim.sizes[i]
            # Across the narrower side first; each closing axis at both wrist turns (the hand
            # and wrist are lopsided: the mirrored wrist often clears a tall neighbour).
            quarters = (1, 3, 0, 2) if size[0] < size[1] else (0, 2, 1, 3)
            # Each with the fingers at the middle of the box's faces, then slid along them to
            # either end: the hand and wrist move away from a neighbour on that side. Then the
            # same with a shallow grasp: the wrist rides higher over a tall neighbour. Where
            # none of these passes, all of them once more `tight` (see _check).
            reasons = []
            for tight in passes:
                for depth in dict.fromkeys(depths):
                    for quarter in quarters:
                        if size[int(quarter % 2 == 0)] / 2 + 1e-3 > cfg.finger_stroke:
                            continue
                        for shift in self._shifts(size, quarter):
                            plan, reason = self._check(
                                i, start, dest, quarter, safe, others, depth, shift, tight
                            )
                            if not reason:
                                return plan[0], plan[1], ""
                            reasons.append(reason)
            reason = keys.SIM_COLLISION if keys.SIM_COLLISION in reasons else keys.SIM_UNREACHABLE
            return [], [], reason
        finally:
            p.restoreState(state, physicsClientId=sim.client)
            p.removeState(state, physicsClientId=sim.client)

    @staticmethod
    def _shifts(size: np.ndarray, quarter: int) -> list[np.ndarray]:
        """Grasp points along the fingers' faces: the middle, then both ends (fingers still on the box)."""
        along = 0 if quarter % 2 == 0 else 1  # even quarters close along y: the faces run along x
        reach = size[along] / 2 - FINGER_HALF_WIDTH
        out = [np.zeros(2)]
        if reach > SHIFT_MIN:
            for sign in (1.0, -1.0):
                shift = np.zeros(2)
                shift[along] = sign * reach
                out.append(shift)
        return out

    def _config_collides(
        self, q, w: Waypoint, i: int, grip: tuple, obstacles: list[int], low: float, always: bool = False
    ) -> bool:
        """Whether the arm at joints `q` (and the box it carries at w, held by `grip`) cuts into an obstacle.

        Skipped above `low` (everything's top): gripper down, the hanging arm is never below
        its fingertips nor the held box below its bottom. A bridge between IK branches
        (`always`) swings the hand off vertical, so every one of its steps is checked.
        """
        sim = self.sim
        self.panda.place(q)
        hand = self.panda.hand_pose()[0]
        bodies = [self.panda.body]
        bottom = hand[2] - FINGERTIP_BELOW_HAND
        if w.carrying:  # the held box as the hand holds it, tilted with the hand on a bridge
            self._carry(sim.body_ids[i], grip)
            bottom = min(bottom, p.getAABB(sim.body_ids[i], physicsClientId=sim.client)[0][2])
            bodies.append(sim.body_ids[i])
        if not always and bottom > low:  # above everything: nothing to hit
            return False
        return self._collides(bodies, obstacles) is not None

    def _bridge(
        self, q0, q1, w: Waypoint, i, grip, obstacles, low
    ) -> list[tuple[np.ndarray, Waypoint]] | None:
        """Joint-space steps from q0 to q1 (an IK branch switch), or None if one collides."""
        count = int(np.ceil(np.abs(q1[:8] - q0[:8]).max() / BRIDGE_STEP))
        out = []
        for t in np.arange(1, count) / count:
            q = q0 + t * (q1 - q0)
            if self._config_collides(q, w, i, grip, obstacles, low, always=True):
                return None
            out.append((q, Waypoint(self.panda.hand_pose()[0], w.fingers, w.carrying)))
        return out

    def _descent(
        self, leg: list[Waypoint], i, grip, obstacles, low, quarter, near: np.ndarray
    ) -> list[np.ndarray] | None:
        """Joints down a vertical leg, planned from its bottom up; None if no IK branch has a free one.

        Each collision-free IK branch at the bottom (grasp or release), nearest to `near`
        (the joints at the top) first, is followed upward continuously (the rail stays
        put); the first whose every waypoint is free wins. A switch between branches then
        happens at the top, above everything, not beside a neighbour on the way down, where
        the swinging hand or the held box meets it.
        """
        bottom = leg[-1]
        branches = self.panda.branches(bottom.hand, bottom.fingers, quarter)
        for q in sorted(branches, key=lambda b: float(np.abs(b[:8] - near[:8]).max())):
            if self._config_collides(q, bottom, i, grip, obstacles, low):
                continue
            chain = [q]
            for w in reversed(leg[:-1]):
                up = self._continue(chain[-1], w, i, grip, obstacles, low, quarter)
                if up is None:
                    break
                chain.append(up)
            else:
                return chain[::-1]
        return None

    def _continue(self, q, w: Waypoint, i, grip, obstacles, low, quarter) -> np.ndarray | None:
        """Joints for waypoint w on q's IK branch (the rail stays put), or None if off it or colliding."""
        nxt, miss = self.panda.solve(w.hand, q, w.fingers, quarter, 6)
        if miss > IK_MISS or np.abs(nxt[:8] - q[:8]).max() > BRANCH_JUMP:
            return None
        return None if self._config_collides(nxt, w, i, grip, obstacles, low) else nxt

    def _check(self, i, start, dest, quarter, safe, others, depth, shift, tight=False):
        """(joints, waypoints) of the move with this grasp, and "", or (None, the reason it is refused).

        `tight`: the fallback. The fingers open only TIGHT_MARGIN wider than the box (for a
        neighbour closer than the finger plus FINGER_MARGIN), and both descents are planned
        from their bottom up (_descent).
        """
        sim = self.sim
        # The box upright in the hand, gripped at the grasp height (the planned grasp).
        pick = [*(start[:2] + shift).tolist(), self._grasp_height(i, start, depth)]
        inv_pos, inv_orn = p.invertTransform(pick, self.panda.down[quarter])
        grip = p.multiplyTransforms(inv_pos, inv_orn, sim._centre(i, start).tolist(), [0, 0, 0, 1])
        margin = TIGHT_MARGIN if tight else FINGER_MARGIN
        points = self._waypoints(i, start, dest, quarter, safe, depth, shift, margin)
        obstacles = [sim.body_ids[k] for k in others] + sim.table_ids
        low_tops = sim.poses()[:, 2] + sim.sizes[:, 2]
        low = max([0.0, *low_tops[others]]) + 0.01
        # The grasp and the release first, on every IK branch: where both collide on all of
        # them, no path helps, and checking these two poses costs far less than the path.
        first_carried = next(k for k, w in enumerate(points) if w.carrying)
        last_carried = max(k for k, w in enumerate(points) if w.carrying)
        for w in (points[first_carried - 1], points[last_carried]):
            branches = self.panda.branches(w.hand, w.fingers, quarter)
            if not any(not self._config_collides(b, w, i, grip, obstacles, low) for b in branches):
                return None, keys.SIM_COLLISION if branches else keys.SIM_UNREACHABLE
        q, previous = self.home.copy(), self.home_hand
        qs, planned = [], []
        reason = ""
        for index, w in enumerate(points):
            if tight and w.leg in DESCENTS:  # planned bottom up: cross to its branch at the top, go down
                if points[index - 1].leg == w.leg:
                    continue
                leg = [v for v in points if v.leg == w.leg]
                chain = self._descent(leg, i, grip, obstacles, low, quarter, q)
                if chain is None:
                    return None, keys.SIM_COLLISION
                if np.abs(chain[0][:8] - q[:8]).max() > BRANCH_JUMP:
                    bridge = self._bridge(q, chain[0], w, i, grip, obstacles, low)
                    if bridge is None:
                        return None, keys.SIM_COLLISION
                    for bq, bw in bridge:
                        qs.append(bq)
                        planned.append(bw)
                qs += [c.copy() for c in chain]
                planned += leg
                q, previous = chain[-1].copy(), leg[-1].hand
                continue
            if tight and w.leg - 1 in DESCENTS:  # back up the way it came down, on the same branch
                up = self._continue(q, w, i, grip, obstacles, low, quarter)
                if up is None:
                    return None, keys.SIM_COLLISION
                q, previous = up, w.hand
                qs.append(q.copy())
                planned.append(w)
                continue
            # The rail follows the hand: it keeps the seed's offset between rail and hand.
            rail = q[0] + w.hand[0] - previous[0]
            seeded, miss = self.panda.reach(w.hand, q, w.fingers, quarter, rail)
            previous = w.hand
            candidates = [seeded] if miss <= IK_MISS else self.panda.branches(w.hand, w.fingers, quarter)
            chosen = None
            for k, candidate in enumerate(candidates):
                if self._config_collides(candidate, w, i, grip, obstacles, low):
                    reason = keys.SIM_COLLISION
                    if k == len(candidates) - 1 and k == 0:  # plan around: the other IK branches
                        candidates += self.panda.branches(w.hand, w.fingers, quarter)
                    continue
                bridge = []
                if np.abs(candidate[:8] - q[:8]).max() > BRANCH_JUMP:
                    bridge = self._bridge(q, candidate, w, i, grip, obstacles, low)
                    if bridge is None:
                        reason = keys.SIM_COLLISION
                        if k == len(candidates) - 1 and k == 0:
                            candidates += self.panda.branches(w.hand, w.fingers, quarter)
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
    def _close_on(self, body: int, q: np.ndarray) -> np.ndarray | None:
        """Finger openings that touch `body` from the open pose `q`, or None if either finger misses.

        Each finger closes by its gap to the box (PyBullet's closest points along the
        closing axis), so an off-centre grasp leaves the box where it stands; a finger
        whose gap is wider than its opening, or that ends up not touching, finds nothing.
        """
        c = self.sim.client
        fingers = q[8:10].copy()
        for k, link in enumerate(self.panda.finger_links):
            points = p.getClosestPoints(self.panda.body, body, 0.1, linkIndexA=link, physicsClientId=c)
            if not points:
                return None
            gap = min(point[8] for point in points)
            fingers[k] -= max(gap, 0.0)
            if fingers[k] < 0.0:
                return None
        self.panda.place(np.concatenate([q[:8], fingers]))
        for link in self.panda.finger_links:
            points = p.getClosestPoints(self.panda.body, body, TOUCH_TOL, linkIndexA=link, physicsClientId=c)
            if not points:
                return None
        return fingers

    def _carry(self, body: int, grip: tuple) -> None:
        """Put the held box where the hand holds it (kinematic: the grasp is rigid)."""
        hand_pos, hand_orn = self.panda.hand_pose()
        pos, orn = p.multiplyTransforms(hand_pos.tolist(), hand_orn.tolist(), *grip)
        p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self.sim.client)
        p.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0), physicsClientId=self.sim.client)

    def move(
        self, i: int, believed: np.ndarray, dest: np.ndarray, passes: tuple[bool, ...] = (False, True)
    ) -> MoveResult:
        """Pick object i (where the robot believes it is) and place it at `dest`; settle; judge.

        `passes`: which grasp searches the plan makes (see `plan`); all by default.

        The arm follows its checked path kinematically (joints set waypoint by waypoint,
        the held box carried rigidly with the hand): what was checked is what runs, and
        the scene is not stepped while the arm moves. Physics takes over at the release:
        the box drops the last `RELEASE_DROP` and everything settles for `settle_steps`.
        With perception error the real box sits off the planned grasp; the held box is
        checked against the scene at every low waypoint, and a penetration is a collision.
        """
        sim, cfg = self.sim, self.cfg
        clock = time.perf_counter()
        steps0 = sim.steps
        before = sim.poses()
        qs, points, reason = self.plan(i, np.asarray(believed, float), np.asarray(dest, float), passes)
        if reason:
            return MoveResult(False, reason, wall_time=time.perf_counter() - clock)
        hands = np.array([w.hand for w in points])
        length = float(np.linalg.norm(np.diff(np.vstack([self.home_hand, hands]), axis=0), axis=1).sum())
        body = sim.body_ids[i]
        others = [sim.body_ids[k] for k in range(len(sim.body_ids)) if k != i] + sim.table_ids
        low = max([0.0, *(before[:, 2] + sim.sizes[:, 2])[[k for k in range(len(before)) if k != i]]]) + 0.01
        grip = None  # the box's pose in the hand's frame while held
        held = None  # finger openings that touch the box
        path, orientations = [], []
        failure = ""
        for k, (q, w) in enumerate(zip(qs, points)):
            if w.carrying and grip is None:  # at the grasp pose: close until both fingers touch
                held = self._close_on(body, qs[k - 1])
                if held is None:
                    failure = keys.SIM_SLIPPED
                    break
                hand_pos, hand_orn = self.panda.hand_pose()
                obj_pos, obj_orn = p.getBasePositionAndOrientation(body, physicsClientId=sim.client)
                inv_pos, inv_orn = p.invertTransform(hand_pos.tolist(), hand_orn.tolist())
                grip = p.multiplyTransforms(inv_pos, inv_orn, obj_pos, obj_orn)
            if not w.carrying and grip is not None:  # at the release: open, let go
                grip = held = None
            q = q.copy()
            if held is not None:
                q[8:10] = held
            self.panda.place(q)
            hand_pos, hand_orn = self.panda.hand_pose()
            if grip is not None:
                self._carry(body, grip)
                if hand_pos[2] - sim.sizes[i, 2] < low and self._collides([body], others) is not None:
                    failure = keys.SIM_COLLISION  # the real box is not where the plan put it
                    break
            path.append(hand_pos)
            orientations.append(hand_orn)
        self.go_home()
        sim.settle()
        result = MoveResult(
            False,
            failure,
            length,
            length / cfg.speed,
            sim.steps - steps0,
            hand_path=np.array(path).reshape(-1, 3),
            hand_orientation=np.array(orientations).reshape(-1, 4),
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
