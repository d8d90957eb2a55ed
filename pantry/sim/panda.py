"""The Franka Panda of pybullet_data, hung upside down from an overhead rail along x.

No fixed base beside the 0.8 x 0.9 m table reaches all of it with the gripper
pointing down (the Panda reaches about 0.85 m). Hung at `mount_height` above the
middle line `y = rail_y`, on a prismatic joint along x, every footprint centre is
at most 0.45 m off the arm's axis and every height from the table to 0.9 m is in
reach (tests/sim/test_arm.py checks a grid of them).

The model is the stock URDF with three edits, made on a copy at load time: a root
link `rail` with the prismatic `rail_joint` above `panda_link0`, a finger
stroke of `finger_stroke` per finger (the stock 0.04 m cannot straddle the
0.085 m tuna can), and each finger on a slim rod `finger_extension` long (a
hardware choice: the stock fingertips are 4 cm below a palm 20 cm long, so any
neighbour 2 cm taller than the box within 10 cm of it along the closing axis is
in the palm's way). The rail hangs `finger_extension` higher, so the arm's reach
about the point between the fingertips is the stock one.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import pybullet_data

from pantry.config import FINGER_FORCE, FINGER_FRICTION, SimConfig
from pantry.sim.bullet import p

RAIL_LIMITS = (-0.45, 1.25)  # metres along x: past both table edges, so the arm can park out of view
PARK_X = -0.35  # the rail position while the camera looks: beside the table, out of the image
ARM_REST = (0.0, 0.0, 0.0, -1.8, 0.0, 1.8, 0.785)  # a folded pose the IK starts from
# Seeds for the hanging arm, (hand x - rail x, joints 1-7): PyBullet's IK ignores joint limits
# and, from a poor seed, lands outside them; from one of these it reaches every point of a
# grid over the table gripper-down (found by sampling joint space and a greedy set cover).
HANGING_SEEDS = (
    (0.2, (-1.443, -0.517, 1.031, -1.444, -2.824, 2.061, -0.109)),
    (0.2, (0.169, 0.824, -1.337, -0.937, -2.272, 1.875, -1.671)),
    (0.2, (-1.097, -1.07, 1.732, -2.457, -1.688, 1.146, -2.128)),
    (0.2, (-1.697, 1.188, 1.131, -1.849, 1.859, 0.979, -0.075)),
    (-0.3, (-2.103, -1.498, -0.217, -1.405, 1.497, 2.822, -0.954)),
    (-0.3, (0.39, -0.834, 0.823, -2.342, -2.481, 1.59, -0.825)),
    (-0.5, (1.287, 0.461, 0.548, -2.986, 0.894, 0.261, 0.631)),
)
GRIPPER_DOWN_YAW = 0.0  # hand yaw at which the fingers close along world y (checked in tests)
SEED_MARGIN = 0.15  # radians: a seeded solution this clear of the joint limits is kept as is
IK_TOLERANCE = 0.003  # metres: a hand target the solver misses by more is unreachable
ARM_FORCE = 300.0  # N m per joint motor; the stock limits are 87 and 12
RAIL_FORCE = 2000.0
FINGER_GEAR_FORCE = 200.0  # N the gear between the fingers may exert to keep them symmetric


FINGER_JOINT_Z = 0.0584  # the stock URDF: the fingers' joints below the hand's frame
GRASP_TARGET_Z = 0.105  # the stock URDF: the point between the fingertips below the hand's frame
# The rod behind each finger pad (finger frame: y away from the grasped box, z down the finger),
# set back from the pad's face so that only the pad touches what it holds.
ROD_WIDTH, ROD_SET_BACK, ROD_OUTER = 0.021, 0.008, 0.0264


# A flat pad on each finger's face (finger frame: the stock collision mesh's face is the plane
# y = 0, 17 mm wide in x, from z = 36 to 54 mm), PAD_PROUD in front of it: box on box, PyBullet
# finds a patch of up to four contacts where the stock mesh gives one point, about which a held
# box pivots and falls out of the grip.
PAD_SIZE = (0.017, 0.002, 0.018)  # x, y (thickness), z
PAD_Z = 0.045  # the pad's centre below the finger's joint
PAD_PROUD = 0.0005  # metres in front of the stock face


def _pad(side: float) -> str:
    """The collision box of a finger's pad (`side` -1 for the mirrored finger)."""
    y = side * (PAD_SIZE[1] / 2 - PAD_PROUD)
    size = " ".join(f"{v:.6f}" for v in PAD_SIZE)
    return f'<collision><origin rpy="0 0 0" xyz="0 {y:.6f} {PAD_Z}"/><geometry><box size="{size}"/></geometry></collision>'


def _rod(length: float, side: float) -> str:
    """A visual and a collision box for the rod above a finger (`side` -1 for the mirrored finger)."""
    thick = ROD_OUTER - ROD_SET_BACK
    origin = f'<origin rpy="0 0 0" xyz="0 {side * (ROD_SET_BACK + thick / 2):.6f} {-length / 2:.6f}"/>'
    box = f'<geometry><box size="{ROD_WIDTH} {thick:.6f} {length:.6f}"/></geometry>'
    return f'<visual>{origin}{box}<material name="panda_white"/></visual><collision>{origin}{box}</collision>'


@functools.cache
def rail_panda_urdf(finger_stroke: float, finger_extension: float = 0.0) -> str:
    """The rail-mounted Panda's URDF text (absolute mesh paths), built once per process."""
    folder = Path(pybullet_data.getDataPath()) / "franka_panda"
    text = (folder / "panda.urdf").read_text().replace("package://meshes", str(folder / "meshes"))
    lo, hi = RAIL_LIMITS
    rail = (
        '<link name="rail"><inertial><mass value="0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>\n'
        '  <joint name="rail_joint" type="prismatic"><parent link="rail"/><child link="panda_link0"/>'
        '<origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>'
        f'<limit effort="{RAIL_FORCE}" lower="{lo}" upper="{hi}" velocity="2.0"/></joint>\n'
        '  <link name="panda_link0">'
    )
    text = text.replace('<link name="panda_link0">', rail, 1)
    text = text.replace('upper="0.04" velocity="0.2"', f'upper="{finger_stroke}" velocity="0.2"')
    for name, side in (("panda_leftfinger", 1.0), ("panda_rightfinger", -1.0)):
        head = f'<link name="{name}">'
        text = text.replace(head, head + _pad(side), 1)
    if finger_extension > 0:
        z = FINGER_JOINT_Z + finger_extension
        text = text.replace(f'xyz="0 0 {FINGER_JOINT_Z}"', f'xyz="0 0 {z:.6f}"')
        text = text.replace(
            f'xyz="0 0 {GRASP_TARGET_Z}"', f'xyz="0 0 {GRASP_TARGET_Z + finger_extension:.6f}"'
        )
        for name, side in (("panda_leftfinger", 1.0), ("panda_rightfinger", -1.0)):
            head = f'<link name="{name}">'
            text = text.replace(head, head + _rod(finger_extension, side), 1)
    return text


def load_rail_panda(
    client: int, finger_stroke: float, finger_extension: float, base: list[float], orientation
) -> int:
    """Load the rail-mounted Panda into `client`; its body id.

    PyBullet reads a URDF only from a file, and reads it (and its meshes) whole while
    loading: the file lives in a temporary folder that is gone once the body exists.
    """
    with tempfile.TemporaryDirectory(prefix="pantry-panda-") as folder:
        path = Path(folder) / "panda_rail.urdf"
        path.write_text(rail_panda_urdf(finger_stroke, finger_extension))
        return p.loadURDF(str(path), base, orientation, useFixedBase=True, physicsClientId=client)


class Panda:
    """The arm in one physics client: joint indices, IK, and the motors' targets."""

    def __init__(self, client: int, cfg: SimConfig) -> None:
        self.client, self.cfg = client, cfg
        self.branch_cache: dict[
            tuple, list[np.ndarray]
        ] = {}  # branches(): (target, fingers, quarter) -> joints
        flip = p.getQuaternionFromEuler([np.pi, 0.0, 0.0])
        # Raised by the finger extension: the reach about the grasp point stays the stock arm's.
        base = [0.0, cfg.rail_y, cfg.mount_height + cfg.finger_extension]
        self.body = load_rail_panda(client, cfg.finger_stroke, cfg.finger_extension, base, flip)
        names = [p.getJointInfo(self.body, j, physicsClientId=client)[1].decode() for j in range(self._n)]
        self.rail = names.index("rail_joint")
        self.arm = [names.index(f"panda_joint{k}") for k in range(1, 8)]
        self.fingers = [names.index("panda_finger_joint1"), names.index("panda_finger_joint2")]
        self.finger_links = list(self.fingers)  # a joint's child link has the joint's index
        self.hand = names.index("panda_grasptarget_hand")  # the point between the fingertips
        self.movable = [self.rail, *self.arm, *self.fingers]  # the order IK returns them in
        # The rail stands under the target; a stiff damping keeps the solver from sliding it.
        self._damping = [1e3] + [0.01] * (len(self.movable) - 1)
        # Gripper down at quarter turn k about the vertical: the fingers close along world y
        # for even k, along x for odd k; k and k + 2 mirror the wrist (link 7 is lopsided).
        self.down = [
            p.getQuaternionFromEuler([np.pi, 0.0, GRIPPER_DOWN_YAW + k * np.pi / 2]) for k in range(4)
        ]
        limits = [p.getJointInfo(self.body, j, physicsClientId=client)[8:10] for j in self.arm]
        self._lower, self._upper = np.array(limits).T

        # The Franka's fingers move together (one motor, a rack): a gear between the two
        # joints keeps them symmetric about the hand. Two independent motors, each pressing
        # with its force limit, hold a box with no stiffness along the closing axis: it drifts
        # with the fingers under any sideways pull (1 cm over a move, measured).
        gear = p.createConstraint(
            self.body,
            self.fingers[0],
            self.body,
            self.fingers[1],
            p.JOINT_GEAR,
            [1, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            physicsClientId=client,
        )
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=FINGER_GEAR_FORCE, physicsClientId=client)
        for finger in self.fingers:  # the grip's friction, as pantry.config.check_gripper counts it
            p.changeDynamics(self.body, finger, lateralFriction=FINGER_FRICTION, physicsClientId=client)
        self.set_joints(self.park_pose())

    @property
    def _n(self) -> int:
        return p.getNumJoints(self.body, physicsClientId=self.client)

    def park_pose(self) -> np.ndarray:
        """Rail beside the table, arm folded, fingers open: out of the camera's view."""
        return np.array([PARK_X, *ARM_REST, self.cfg.finger_stroke, self.cfg.finger_stroke])

    def joints(self) -> np.ndarray:
        states = p.getJointStates(self.body, self.movable, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def set_joints(self, q: np.ndarray) -> None:
        """Teleport the joints (planning, and the start of an episode); motors hold them there."""
        self.place(q)
        self.drive(q)

    def place(self, q: np.ndarray) -> None:
        """Put the joints at `q`, at rest, in one call (planning does this thousands of times a move)."""
        p.resetJointStatesMultiDof(
            self.body,
            self.movable,
            [[float(v)] for v in q],
            [[0.0]] * len(self.movable),
            physicsClientId=self.client,
        )

    def drive(self, q: np.ndarray) -> None:
        """Position-control targets for rail, arm and fingers."""
        c = self.client
        p.setJointMotorControl2(
            self.body, self.rail, p.POSITION_CONTROL, float(q[0]), force=RAIL_FORCE, physicsClientId=c
        )
        p.setJointMotorControlArray(
            self.body,
            self.arm,
            p.POSITION_CONTROL,
            targetPositions=[float(v) for v in q[1:8]],
            forces=[ARM_FORCE] * 7,
            physicsClientId=c,
        )
        p.setJointMotorControlArray(
            self.body,
            self.fingers,
            p.POSITION_CONTROL,
            targetPositions=[float(v) for v in q[8:10]],
            forces=[FINGER_FORCE] * 2,
            physicsClientId=c,
        )

    def hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, quaternion xyzw) of the point between the fingertips."""
        state = p.getLinkState(
            self.body, self.hand, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.array(state[4]), np.array(state[5])

    def reach(
        self,
        target: np.ndarray,
        seed: np.ndarray | None,
        fingers: float,
        quarter: int = 0,
        rail: float | None = None,
    ) -> tuple[np.ndarray, float]:
        """Joints for the hand at `target` (gripper down): from `seed` first, else from HANGING_SEEDS.

        `rail` is where the rail should stand for the seeded try (default: the seed's). The
        seeded solution is kept when it is clear of the joint limits; otherwise the solution
        farthest from them wins.
        """
        best_q, best, best_score = np.zeros(len(self.movable)), np.inf, -np.inf
        tries = [] if seed is None else [(seed, seed[0] if rail is None else rail)]
        for offset, joints in HANGING_SEEDS:
            tries.append((self._seed(joints, fingers, quarter), target[0] - offset))
        for k, (q0, rail_x) in enumerate(tries):
            if not RAIL_LIMITS[0] <= rail_x <= RAIL_LIMITS[1]:
                continue
            q0 = np.array(q0, dtype=np.float64)
            q0[0] = rail_x
            q, miss = self.solve(target, q0, fingers, quarter, iterations=6)
            if miss > 1e-3:
                continue
            margin = self.limit_margin(q)
            if k == 0 and seed is not None and margin > SEED_MARGIN:
                return q, miss  # continuous with the seed: no jump
            score = margin
            if score > best_score:
                best_q, best, best_score = q, miss, score
        if best == np.inf:  # nothing within a millimetre: say by how much the seeded try missed
            return (
                self.solve(target, tries[0][0], fingers, quarter, iterations=6) if tries else (best_q, best)
            )
        self.set_joints(best_q)
        return best_q, best

    def _seed(self, joints, fingers: float, quarter: int) -> np.ndarray:
        """A HANGING_SEEDS entry for quarter turn `quarter`: a half turn more or less of joint 7."""
        q = np.array([0.0, *joints, fingers, fingers])
        if quarter >= 2:
            q[7] += np.pi if q[7] + np.pi <= self._upper[6] else -np.pi
        return q

    def branches(self, target: np.ndarray, fingers: float, quarter: int = 0) -> list[np.ndarray]:
        """Every distinct solution for `target` that HANGING_SEEDS lead to (for planning around).

        Kept in `branch_cache` (emptied by the planner per move): a plan asks for the same grasp
        and release poses again in each pass and in the fallback's descents, seven solves each.
        """
        key = (*np.asarray(target, float).round(9).tolist(), round(float(fingers), 9), quarter)
        if key in self.branch_cache:
            return [q.copy() for q in self.branch_cache[key]]
        out: list[np.ndarray] = []
        for offset, joints in HANGING_SEEDS:
            rail_x = target[0] - offset
            if not RAIL_LIMITS[0] <= rail_x <= RAIL_LIMITS[1]:
                continue
            seed = self._seed(joints, fingers, quarter)
            seed[0] = rail_x
            q, miss = self.solve(target, seed, fingers, quarter, 6)
            if miss <= 1e-3 and all(np.abs(q - other).max() > 0.05 for other in out):
                out.append(q)
        self.branch_cache[key] = [q.copy() for q in out]
        return out

    def limit_margin(self, q: np.ndarray) -> float:
        """Radians between the arm's joints and their nearest limit."""
        arm = q[1:8]
        return float(np.min(np.minimum(arm - self._lower, self._upper - arm)))

    def solve(
        self,
        target: np.ndarray,
        seed: np.ndarray,
        fingers: float,
        quarter: int = 0,
        iterations: int = 8,
    ) -> tuple[np.ndarray, float]:
        """Joints that put the hand at `target` pointing down, starting from `seed`; and the miss in metres.

        The fingers close along world y for an even `quarter`, along x for an odd one. A solution outside
        the joint limits counts as a miss of infinity.

        Leaves the robot at the solution (planning only: call `set_joints` to put it back).
        PyBullet's damped least squares converges from a nearby seed in a few rounds; the
        rail is one of its joints, so the solver also chooses where along x the arm stands.
        """
        q = np.array(seed, dtype=np.float64)
        rail = q[0]
        q[8:10] = fingers
        self.set_joints(q)
        miss = np.inf
        for _ in range(iterations):
            solution = p.calculateInverseKinematics(
                self.body,
                self.hand,
                target.tolist(),
                self.down[quarter],
                maxNumIterations=100,
                residualThreshold=1e-5,
                jointDamping=self._damping,
                physicsClientId=self.client,
            )
            q = np.array(solution)
            q[8:10] = fingers
            q[0] = rail
            self.place(q)
            miss = float(np.linalg.norm(self.hand_pose()[0] - target))
            if miss < 1e-4:
                break
        arm = q[1:8]  # the solver ignores limits: wrap whole turns back into them, then check
        arm += 2 * np.pi * np.where(arm < self._lower, 1, 0) - 2 * np.pi * np.where(arm > self._upper, 1, 0)
        if np.any(arm < self._lower - 1e-6) or np.any(arm > self._upper + 1e-6):
            miss = np.inf
        return q, miss
