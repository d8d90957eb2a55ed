"""Paths for the rail-mounted Panda, planned against what the robot believes, not the simulator.

    planner = MotionPlanner(cfg)                              # a physics client of its own
    planner.use(table, sizes, believed)                       # the perceived scene, as boxes
    plan = planner.plan(i, believed, dest)                    # Plan: joints, waypoints, reason

The planner keeps a second PyBullet client with its own copy of the arm, the table and
one box per object of the catalog's size, standing where the robot believes it stands
(an object it believes nothing about, a non-finite pose, is left out). Every check is
made there: the simulated world's bodies are never read, so a perception error is an
obstacle in the wrong place, as it would be on a robot. Nothing in this client is ever
stepped; the arm and a carried box are put at each waypoint kinematically.

One move: from home (rail beside the table, hand high) rise to a safe height, travel
above the object, descend, close, lift, transport, descend, release, rise, go home. The
safe height clears everything standing, the carried box included, by `clearance`. Joint
targets come from PyBullet's IK at waypoints `waypoint_spacing` apart, each one checked
for penetration (`collision`) and for reach (`unreachable`). Grasp choices, in order:
across the narrower side, at both wrist turns (the Franka's wrist is lopsided), each with
the fingers at the middle of the faces, then slid to either end; all of it at a tall box's
mid-height (its centre of mass: a tall box held near its top pivots in the grip), then
`grasp_depth` below its top, then with a shallow grasp (`SHALLOW_GRASP` below the top)
that lifts the wrist over a tall neighbour.
Where all are refused, all once more "tight": the descents to the grasp and the release
are planned from the bottom up, so that a switch of IK branch happens above everything
rather than beside a neighbour, with the fingers opened `FINGER_MARGIN` wider than the box,
then narrower (`FALLBACK_MARGINS`, down to `TIGHT_MARGIN`) while a finger is in the way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pantry import keys
from pantry.config import FINGER_CLEARANCE, SimConfig
from pantry.sim.bullet import p
from pantry.sim.panda import PARK_X, RAIL_LIMITS, Panda
from pantry.sim.scene import SimScene
from pantry.world import Table

HOME_Z = 0.9  # hand height at home and the highest safe height the arm reaches everywhere
RELEASE_DROP = 0.0005  # metres above its destination where the box is let go
FINGER_MARGIN = 0.008  # open each finger this much wider than the box's half-width
# The fallback (see MotionPlanner.plan) for a neighbour closer than the finger (about 18 mm thick
# at the pad, 28 mm at its root) plus FINGER_MARGIN, e.g. a goal beside a box that has not moved
# yet: each finger opens only this much wider than the box, on the way down to it and to let go.
TIGHT_MARGIN = 0.001
# The fallback's openings, widest first: planned bottom up, a grasp is tried at FINGER_MARGIN
# before anything narrower, and narrower only while a finger is what the path meets. A 1 mm
# opening leaves nothing for perception's 1-2 mm: measured (n = 5, scene 0), a tuna can whose
# usual plan was refused for an IK branch switch alone (nothing in the way) was taken tight,
# the pad came down on its rim and flipped it onto its side.
FALLBACK_MARGINS = (FINGER_MARGIN, 0.004, 0.002, TIGHT_MARGIN)
FINGER_LINKS = ("panda_leftfinger", "panda_rightfinger")  # the links whose hit a narrower opening may avoid
DEEP_GRASP_HEIGHT = (
    0.12  # metres: a box taller than this is gripped at its mid-height first (MotionPlanner.plan)
)
SHALLOW_GRASP = 0.008  # metres below the top: the fallback grasp (the finger pads are about 18 mm tall)
FINGER_HALF_WIDTH = 0.012  # metres: half the finger pad's width along the box's face
SHIFT_MIN = 0.01  # a face shorter than the pad plus twice this is gripped at its middle only
CONTACT_TOL = 5e-4  # metres of penetration a path may show before it counts as a collision
# The held box may overlap a neighbour more: the world lets boxes stand flush, and the settled
# simulator's poses are a fraction of a millimetre off the world's, so a box put down against a
# neighbour overlaps it by that much (the settling pushes them apart, far below disturb_tol).
HELD_CONTACT_TOL = 2e-3
PLACE_GAP = (
    0.0015  # metres: a box is put down at least this far from a neighbour beside it (clear_of_neighbours)
)
FINGERTIP_BELOW_HAND = 0.012  # the fingertips reach this far below the hand's grasp point
IK_MISS = 0.003  # metres: a waypoint missed by more is unreachable
BRANCH_JUMP = 0.5  # radians in one waypoint: the IK switched to another branch
RAIL_DRIFT = 0.003  # metres per waypoint the rail may drift under a carried box (MotionPlanner._carried)
BRIDGE_STEP = 0.1  # radians per step of the joint-space move across a branch switch
DESCENTS = (2, 5)  # the legs of a move (_waypoints) that go down to the grasp and to the release
GRASP_LEG, RELEASE_LEG = 2, 5  # the legs that end at the grasp pose and at the release pose
AWAY = np.array([0.0, 0.0, -10.0])  # where an object with no believed pose waits in the planning client


@dataclass
class Waypoint:
    hand: np.ndarray  # (3,) hand target
    fingers: float  # per-finger opening
    carrying: bool
    leg: int = -1  # which leg of the move (_waypoints) it is on; -1: a bridge between IK branches


@dataclass
class Plan:
    """A checked path: joint targets and the waypoints they reach, or the reason there is none."""

    joints: list[np.ndarray] = field(default_factory=list)  # (10,) rail, 7 arm joints, 2 fingers each
    waypoints: list[Waypoint] = field(default_factory=list)
    reason: str = ""  # "" or keys.SIM_COLLISION / keys.SIM_UNREACHABLE
    width: float = 0.0  # metres: the box's extent across the closing axis (what the fingers hold)


class MotionPlanner:
    """The arm's planning: a physics client of its own with the perceived scene as boxes."""

    def __init__(self, cfg: SimConfig) -> None:
        self.cfg = cfg
        self.start = np.zeros(0)  # the joints the plan being made starts from
        self._ends = (np.zeros(3), np.zeros(3))  # the moved box's start and destination, in _check
        self._leg = 0  # the leg of the waypoint being planned, in _check
        self._floor = 0.0  # metres: no bridge between IK branches below this (_bridge), in _check
        self.hit_finger = False  # whether a finger was among what the last refused check met
        self.world = SimScene(cfg)  # never stepped: the perceived scene, for kinematic checks
        self.panda = Panda(self.world.client, cfg)
        self.home_hand = np.array([PARK_X, cfg.rail_y, HOME_Z])
        self.home, miss = self.panda.reach(self.home_hand, None, cfg.finger_stroke)
        assert miss < IK_MISS, f"the home pose is out of reach ({miss:.4f} m)"
        # Home on the branch that the paths out of it continue on (see Panda.reach).
        below = self.home_hand - np.array([0.0, 0.0, cfg.waypoint_spacing])
        near, _ = self.panda.reach(below, self.home, cfg.finger_stroke)
        self.home, _ = self.panda.solve(self.home_hand, near, cfg.finger_stroke)
        self.panda.set_joints(self.home)

    def close(self) -> None:
        self.world.close()

    def use(self, table: Table, sizes: np.ndarray, believed: np.ndarray) -> None:
        """Stand the planning client's boxes where the robot believes the objects are."""
        sizes = np.asarray(sizes, float)
        if self.world.table != table or not np.array_equal(self.world.sizes, sizes):
            self.world.load_boxes(table, sizes, np.tile(AWAY, (len(sizes), 1)))
        believed = np.asarray(believed, float)
        known = np.isfinite(believed).all(axis=1)
        self.world.set_poses(np.where(known[:, None], believed, AWAY))

    # --- the path -----------------------------------------------------------------
    def _grasp_height(self, i: int, pose: np.ndarray, depth: float) -> float:
        depth = min(depth, self.world.sizes[i, 2] / 2)
        return float(pose[2] + self.world.sizes[i, 2] - depth)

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
        size = self.world.sizes[i]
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
        c = self.world.client
        for body in bodies:
            tol = CONTACT_TOL if body == self.panda.body else HELD_CONTACT_TOL
            for other in others:
                for point in p.getClosestPoints(body, other, 0.0, physicsClientId=c):
                    if point[8] < -tol:
                        self.hit_finger = self.hit_finger or (
                            body == self.panda.body and point[3] in self.panda.finger_links
                        )
                        return other
        return None

    def plan(
        self,
        i: int,
        believed: np.ndarray,
        dest: np.ndarray,
        passes: tuple[bool, ...] = (False, True),
        joints: np.ndarray | None = None,
    ) -> Plan:
        """The checked path of the move, or a Plan whose `reason` says why it is refused.

        `believed` must already stand in the planning client (`use`). `passes`: the searches
        to make, in order: the usual one (False), the tight fallback (True). `joints`: where
        the arm's joints are now, its hand at home (default: `home`); the path starts there,
        so that it continues from the branch the last move ended on.
        """
        world, cfg = self.world, self.cfg
        self.panda.branch_cache.clear()
        self.start = self.home.copy() if joints is None else np.asarray(joints, float).copy()
        believed = np.asarray(believed, float)
        known = np.isfinite(believed).all(axis=1)
        tops = np.where(known, believed[:, 2] + world.sizes[:, 2], 0.0)
        others = [k for k in range(len(believed)) if k != i and known[k]]
        highest = max([0.0, *tops[others]])
        # At the box's middle first (its centre of mass), where the fingers fit beside what stands
        # there: held near its top, a tall box pivots in the grip about the closing axis (the
        # pads' friction creeps under the gravity and carry torques; measured, a 0.19 m box held
        # 20 mm below its top tilted 0.06 rad on the way, landed on a corner and settled 10 mm
        # off: `slipped`). Then `grasp_depth` below the top, then the shallow grasp.
        # Only for a tall box: a short one pivots little, and a refused grasp choice costs planning.
        height = world.sizes[i, 2]
        depths = (cfg.grasp_depth, min(cfg.grasp_depth, SHALLOW_GRASP))
        if height > DEEP_GRASP_HEIGHT:
            depths = (height / 2, *depths)
        depths = tuple(dict.fromkeys(min(d, height / 2) for d in depths))
        carried_below = world.sizes[i, 2] - min(min(depths), world.sizes[i, 2] / 2)  # the lowest it hangs
        safe = max(highest + carried_below, highest + FINGERTIP_BELOW_HAND) + cfg.clearance
        if safe > HOME_Z or not known[i]:
            return Plan(reason=keys.SIM_UNREACHABLE)
        start = believed[i]
        size = world.sizes[i]
        # Across the narrower side first; each closing axis at both wrist turns (the hand
        # and wrist are lopsided: the mirrored wrist often clears a tall neighbour).
        quarters = (1, 3, 0, 2) if size[0] < size[1] else (0, 2, 1, 3)
        # Each with the fingers at the middle of the box's faces, then slid along them to
        # either end: the hand and wrist move away from a neighbour on that side. Then the
        # same with a shallow grasp: the wrist rides higher over a tall neighbour. Where
        # none of these passes, all of them once more `tight` (see _check).
        reasons = []
        try:
            for tight in passes:
                for depth in depths:
                    for quarter in quarters:
                        width = size[int(quarter % 2 == 0)]
                        if width / 2 + FINGER_CLEARANCE > cfg.finger_stroke:
                            continue
                        for shift in self._shifts(size, quarter):
                            for margin in FALLBACK_MARGINS if tight else (FINGER_MARGIN,):
                                self.hit_finger = False
                                plan, reason = self._check(
                                    i, start, dest, quarter, safe, others, depth, shift, tight, margin
                                )
                                if not reason:
                                    return Plan(plan[0], plan[1], "", float(width))
                                reasons.append(reason)
                                if not self.hit_finger:  # a narrower opening would meet the same
                                    break
        finally:
            world.set_pose(i, start)  # checking a path carries the box along it
            self.panda.set_joints(self.home)
        reason = keys.SIM_COLLISION if keys.SIM_COLLISION in reasons else keys.SIM_UNREACHABLE
        return Plan(reason=reason)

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

    def _carry(self, body: int, grip: tuple) -> None:
        """Put the held box where the hand holds it, in the planning client."""
        hand_pos, hand_orn = self.panda.hand_pose()
        pos, orn = p.multiplyTransforms(hand_pos.tolist(), hand_orn.tolist(), *grip)
        p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=self.world.client)

    def _config_collides(
        self, q, w: Waypoint, i: int, grip: tuple, obstacles: list[int], low: float, always: bool = False
    ) -> bool:
        """Whether the arm at joints `q` (and the box it carries at w, held by `grip`) cuts into an obstacle.

        Skipped above `low` (everything's top): gripper down, the hanging arm is never below
        its fingertips nor the held box below its bottom. A bridge between IK branches
        (`always`) swings the hand off vertical, so every one of its steps is checked.
        """
        world = self.world
        self.panda.place(q)
        hand = self.panda.hand_pose()[0]
        bodies = [self.panda.body]
        bottom = hand[2] - FINGERTIP_BELOW_HAND
        box = world.body_ids[i]
        if w.carrying:  # the held box as the hand holds it, tilted with the hand on a bridge
            self._carry(box, grip)
            bottom = min(bottom, p.getAABB(box, physicsClientId=world.client)[0][2])
            bodies.append(box)
        else:  # the arm must not knock the box it goes for, nor the one it has just put down
            leg = w.leg if w.leg >= 0 else self._leg
            world.set_pose(i, self._ends[int(leg > RELEASE_LEG)])
            obstacles = [*obstacles, box]
            low = max(low, float(self._ends[int(leg > RELEASE_LEG)][2] + world.sizes[i, 2]) + 0.01)
        if not always and bottom > low:  # above everything: nothing to hit
            return False
        return self._collides(bodies, obstacles) is not None

    def _bridge(
        self, q0, q1, w: Waypoint, i, grip, obstacles, low
    ) -> list[tuple[np.ndarray, Waypoint]] | None:
        """Joint-space steps from q0 to q1 (an IK branch switch), or None if one collides.

        None as well while a box is held: a branch switch turns the hand off vertical, and a
        box held by friction between two pads pivots in the grip and swings out of it
        (measured: a sugar box tilted 1.9 rad and fell off the table); and below the top of
        everything (`_floor`): driven through physics, the swinging fingers stray a few mm off
        the checked joints and tip the box just put down (measured, the release beside it).
        """
        if w.carrying or w.hand[2] - FINGERTIP_BELOW_HAND < self._floor:
            return None
        count = int(np.ceil(np.abs(q1[:8] - q0[:8]).max() / BRIDGE_STEP))
        out = []
        for t in np.arange(1, count) / count:
            q = q0 + t * (q1 - q0)
            if self._config_collides(q, w, i, grip, obstacles, low, always=True):
                return None
            out.append((q, Waypoint(self.panda.hand_pose()[0], w.fingers, w.carrying)))
        return out

    def _descent(
        self,
        leg: list[Waypoint],
        i,
        grip,
        obstacles,
        low,
        quarter,
        near: np.ndarray,
        after: list[Waypoint] = (),
    ) -> list[np.ndarray] | None:
        """Joints down a vertical leg, planned from its bottom up; None if no IK branch has a free one.

        Each collision-free IK branch at the bottom (grasp or release), nearest to `near`
        (the joints at the top) first, is followed upward continuously (the rail stays
        put); the first whose every waypoint is free wins. A switch between branches then
        happens at the top, above everything, not beside a neighbour on the way down, where
        the swinging hand or the held box meets it. `after`: waypoints that must follow the
        bottom on the same branch (the carried part of the move, `_carried`); their joints
        are appended to the leg's.
        """
        bottom = leg[-1]
        branches = self.panda.branches(bottom.hand, bottom.fingers, quarter)
        for q in sorted(branches, key=lambda b: float(np.abs(b[:8] - near[:8]).max())):
            if self._config_collides(q, bottom, i, grip, obstacles, low):
                continue
            for drift in (0.0, RAIL_DRIFT, -RAIL_DRIFT) if after else (0.0,):
                tail = self._carried(q, bottom.hand, after, i, grip, obstacles, low, quarter, drift)
                if tail is not None:
                    break
            if tail is None:
                continue
            chain = [q]
            for w in reversed(leg[:-1]):
                up = self._continue(chain[-1], w, i, grip, obstacles, low, quarter)
                if up is None:
                    break
                chain.append(up)
            else:
                return chain[::-1] + tail
        return None

    def _carried(self, q, hand, points: list[Waypoint], i, grip, obstacles, low, quarter, drift=0.0):
        """Joints along `points` from q (the hand at `hand`) without leaving q's IK branch, or None.

        The rail follows the hand. No branch switch is allowed with a box in the grip (_bridge),
        so the carried part of a move is planned from the grasp on, at every IK branch there:
        measured (n = 5, scene 10), a box carried from the work area's front to the staging
        strip's far corner left its branch on the way on the usual pass's grasp branch, and
        every grasp choice was refused though nothing stood in the way. Those refusals were
        joints 2 and 5 reaching their limits on the way (the solver's answer wrapped a turn):
        `drift` (metres per waypoint) moves the rail under the hand as it goes, so that the arm
        meets the far end of the carry in another posture.
        """
        out = []
        lo, hi = RAIL_LIMITS
        for w in points:
            seed = q.copy()
            seed[0] = float(np.clip(q[0] + w.hand[0] - hand[0] + drift, lo, hi))
            nxt, miss = self.panda.solve(w.hand, seed, w.fingers, quarter, 6)
            if miss > IK_MISS or np.abs(nxt[:8] - q[:8]).max() > BRANCH_JUMP:
                return None
            if self._config_collides(nxt, w, i, grip, obstacles, low):
                return None
            out.append(nxt)
            q, hand = nxt, w.hand
        return out

    def _continue(self, q, w: Waypoint, i, grip, obstacles, low, quarter) -> np.ndarray | None:
        """Joints for waypoint w on q's IK branch (the rail stays put), or None if off it or colliding."""
        nxt, miss = self.panda.solve(w.hand, q, w.fingers, quarter, 6)
        if miss > IK_MISS or np.abs(nxt[:8] - q[:8]).max() > BRANCH_JUMP:
            return None
        return None if self._config_collides(nxt, w, i, grip, obstacles, low) else nxt

    def _check(self, i, start, dest, quarter, safe, others, depth, shift, tight=False, margin=FINGER_MARGIN):
        """(joints, waypoints) of the move with this grasp, and "", or (None, the reason it is refused).

        `tight`: the fallback: both descents are planned from their bottom up (_descent).
        `margin`: how much wider than the box each finger opens (narrower than FINGER_MARGIN
        for a neighbour closer than the finger plus FINGER_MARGIN).
        """
        world = self.world
        self._ends = (np.asarray(start, float), np.asarray(dest, float))  # box i before and after
        # The box upright in the hand, gripped at the grasp height (the planned grasp).
        pick = [*(start[:2] + shift).tolist(), self._grasp_height(i, start, depth)]
        inv_pos, inv_orn = p.invertTransform(pick, self.panda.down[quarter])
        grip = p.multiplyTransforms(inv_pos, inv_orn, world._centre(i, start).tolist(), [0, 0, 0, 1])
        points = self._waypoints(i, start, dest, quarter, safe, depth, shift, margin)
        obstacles = [world.body_ids[k] for k in others] + world.table_ids
        low_tops = world.poses()[:, 2] + world.sizes[:, 2]  # the believed scene's, box i aside
        low = max([0.0, *low_tops[others]]) + 0.01
        self._floor = max(low, start[2] + world.sizes[i, 2] + 0.01, dest[2] + world.sizes[i, 2] + 0.01)
        # The grasp and the release first, on every IK branch: where both collide on all of
        # them, no path helps, and checking these two poses costs far less than the path.
        first_carried = next(k for k, w in enumerate(points) if w.carrying)
        last_carried = max(k for k, w in enumerate(points) if w.carrying)
        for w in (points[first_carried - 1], points[last_carried]):
            branches = self.panda.branches(w.hand, w.fingers, quarter)
            if not any(not self._config_collides(b, w, i, grip, obstacles, low) for b in branches):
                return None, keys.SIM_COLLISION if branches else keys.SIM_UNREACHABLE
        q, previous = self.start.copy(), self.home_hand
        qs, planned = [], []
        reason = ""
        for index, w in enumerate(points):
            self._leg = w.leg  # a bridge planned on the way to w belongs to w's leg
            if tight and w.carrying:  # planned with the descent to the grasp, on its branch
                continue
            if tight and w.leg in DESCENTS:  # planned bottom up: cross to its branch at the top, go down
                if points[index - 1].leg == w.leg:
                    continue
                leg = [v for v in points if v.leg == w.leg]
                carried = [v for v in points if v.carrying]  # lift, carry, lower: one branch from the grasp
                chain = self._descent(leg, i, grip, obstacles, low, quarter, q, carried)
                if chain is None:
                    return None, keys.SIM_COLLISION
                leg += carried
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
            if w.carrying:  # stay on the branch while it reaches, even near a joint limit (no bridges)
                seed = q.copy()
                seed[0] = rail
                on, miss = self.panda.solve(w.hand, seed, w.fingers, quarter, 6)
                near = miss <= IK_MISS and np.abs(on[:8] - q[:8]).max() <= BRANCH_JUMP
                if near and not self._config_collides(on, w, i, grip, obstacles, low):
                    q, previous = on, w.hand
                    qs.append(q.copy())
                    planned.append(w)
                    continue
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
                    if w.carrying:  # no branch switch with a box in the grip (_bridge): another grasp
                        return None, keys.SIM_COLLISION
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


def clear_of_neighbours(sizes: np.ndarray, believed: np.ndarray, i: int, dest: np.ndarray) -> np.ndarray:
    """`dest` moved so that box i stands at least PLACE_GAP from a neighbour it would touch.

    The world lets boxes stand flush (the staging strip is filled box against box), but a
    box lowered by its grip along a neighbour's face, a fraction of a millimetre into it
    (the perception and grip errors), lands on the neighbour's top edge and slides up
    through the fingers. Only neighbours beside the box's height range count (not its
    carrier); with a neighbour on both sides of an axis it goes to the middle between them.
    """
    sizes, believed, dest = np.asarray(sizes, float), np.asarray(believed, float), np.asarray(dest, float)
    lo, hi = dest[:2] - sizes[i, :2] / 2, dest[:2] + sizes[i, :2] / 2
    down, up = np.zeros(2), np.zeros(2)  # the shifts the neighbours on the + and on the - side ask for
    for k in range(len(sizes)):
        if k == i or not np.isfinite(believed[k]).all():
            continue
        if believed[k, 2] + sizes[k, 2] <= dest[2] + 1e-6 or believed[k, 2] >= dest[2] + sizes[i, 2] - 1e-6:
            continue  # under it (its carrier) or above it
        k_lo, k_hi = believed[k, :2] - sizes[k, :2] / 2, believed[k, :2] + sizes[k, :2] / 2
        for axis in (0, 1):
            other = 1 - axis
            if min(hi[other], k_hi[other]) - max(lo[other], k_lo[other]) <= 0:
                continue  # not beside it along this axis
            ahead, behind = k_lo[axis] - hi[axis], lo[axis] - k_hi[axis]
            if -HELD_CONTACT_TOL <= ahead < PLACE_GAP:
                down[axis] = min(down[axis], ahead - PLACE_GAP)
            if -HELD_CONTACT_TOL <= behind < PLACE_GAP:
                up[axis] = max(up[axis], PLACE_GAP - behind)
    shift = np.where((down < 0) & (up > 0), (down + up) / 2, down + up)
    return dest + np.array([shift[0], shift[1], 0.0])
