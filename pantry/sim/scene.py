"""A pantry Scene as PyBullet bodies: the table, the staging strip, one box per object.

    sim = SimScene(cfg.sim)            # one headless physics client (p.DIRECT)
    sim.load(scene)                    # bodies for scene.pos; body ids <-> object indices
    sim.settle(); sim.poses()          # (n, 3) poses read back in pantry's convention

Poses follow pantry's convention (DESIGN.md section 2): x, y the footprint centre,
z the height of the bottom face, z = 0 on the table top. The table top is the
world plane z = 0, so the two conventions differ only by half a box height.
"""

from __future__ import annotations

import numpy as np

from pantry.config import SimConfig
from pantry.sim.bullet import p
from pantry.world import Scene, Table

TABLE_THICKNESS = 0.05  # the slab under z = 0; only its top face matters
WORK_COLOUR = (0.80, 0.70, 0.55, 1.0)
STAGING_COLOUR = (0.55, 0.65, 0.80, 1.0)


def object_colour(i: int) -> tuple[float, float, float, float]:
    """A fixed colour per object index (the replay's palette does not matter to physics)."""
    hue = (i * 0.618034) % 1.0
    r, g, b = (0.5 + 0.5 * np.cos(2 * np.pi * (hue + k / 3)) for k in range(3))
    return (float(r), float(g), float(b), 1.0)


class SimScene:
    """One physics client holding the table and a scene's boxes; the arm attaches to it."""

    def __init__(self, cfg: SimConfig) -> None:
        self.cfg = cfg
        self.client = p.connect(p.DIRECT)
        self.table: Table | None = None
        self.table_ids: list[int] = []
        self.body_ids: list[int] = []  # body_ids[i] is object i's body
        self.object_of: dict[int, int] = {}  # body id -> object index
        self.sizes = np.zeros((0, 3))
        self.steps = 0  # physics steps taken since the client started
        p.setGravity(0, 0, -cfg.gravity, physicsClientId=self.client)
        p.setTimeStep(cfg.time_step, physicsClientId=self.client)
        p.setPhysicsEngineParameter(
            numSolverIterations=cfg.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=self.client,
        )

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)

    def __enter__(self) -> SimScene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- building ---------------------------------------------------------------
    def _box(self, half: np.ndarray, centre: np.ndarray, mass: float, colour: tuple) -> int:
        c = self.client
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
        visual = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=colour, physicsClientId=c
        )
        # Maximal coordinates (a plain rigid body): stacks rest steadier and step 2.5x faster.
        body = p.createMultiBody(
            mass, shape, visual, centre.tolist(), useMaximalCoordinates=True, physicsClientId=c
        )
        p.changeDynamics(
            body,
            -1,
            lateralFriction=self.cfg.friction,
            restitution=self.cfg.restitution,
            spinningFriction=self.cfg.spinning_friction,
            physicsClientId=c,
        )
        return body

    def _build_table(self, table: Table) -> None:
        for body in self.table_ids:
            p.removeBody(body, physicsClientId=self.client)
        half_t = TABLE_THICKNESS / 2
        work = np.array([table.width / 2, table.depth / 2, half_t])
        strip = np.array([table.width / 2, table.staging_depth / 2, half_t])
        self.table_ids = [
            self._box(work, np.array([table.width / 2, table.depth / 2, -half_t]), 0.0, WORK_COLOUR),
            self._box(
                strip,
                np.array([table.width / 2, table.depth + table.staging_depth / 2, -half_t]),
                0.0,
                STAGING_COLOUR,
            ),
        ]
        self.table = table

    def load(self, scene: Scene) -> None:
        """Replace the boxes with the scene's objects standing at `scene.pos` (at rest)."""
        self.load_boxes(scene.table, scene.sizes, scene.pos)

    def load_boxes(self, table: Table, sizes: np.ndarray, pos: np.ndarray) -> None:
        """Replace the boxes with one of each size standing at `pos` (at rest), on `table`."""
        if self.table != table:
            self._build_table(table)
        for body in self.body_ids:
            p.removeBody(body, physicsClientId=self.client)
        self.sizes = np.array(sizes, dtype=np.float64)
        self.body_ids = []
        for i in range(len(self.sizes)):
            half = self.sizes[i] / 2
            mass = self.cfg.density * float(np.prod(self.sizes[i]))
            self.body_ids.append(self._box(half, self._centre(i, pos[i]), mass, object_colour(i)))
        self.object_of = {body: i for i, body in enumerate(self.body_ids)}

    # --- poses ------------------------------------------------------------------
    def _centre(self, i: int, pose: np.ndarray) -> np.ndarray:
        return np.asarray(pose, dtype=np.float64) + np.array([0.0, 0.0, self.sizes[i, 2] / 2])

    def poses(self) -> np.ndarray:
        """(n, 3) where the objects stand now, in pantry's convention."""
        out = np.empty((len(self.body_ids), 3))
        for i, body in enumerate(self.body_ids):
            position, _ = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            out[i] = position
        out[:, 2] -= self.sizes[:, 2] / 2
        return out

    def tilts(self) -> np.ndarray:
        """(n,) each object's tilt from upright, radians (a toppled box is near pi/2)."""
        out = np.empty(len(self.body_ids))
        for i, body in enumerate(self.body_ids):
            _, quat = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            up = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 2]
            out[i] = float(np.arccos(np.clip(up[2], -1.0, 1.0)))
        return out

    def set_pose(self, i: int, pose: np.ndarray) -> None:
        """Teleport object i to `pose`, upright and at rest."""
        body = self.body_ids[i]
        p.resetBasePositionAndOrientation(
            body, self._centre(i, pose).tolist(), (0, 0, 0, 1), physicsClientId=self.client
        )
        p.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0), physicsClientId=self.client)

    def set_poses(self, pos: np.ndarray) -> None:
        for i in range(len(self.body_ids)):
            self.set_pose(i, pos[i])

    def follow(self, believed: np.ndarray) -> None:
        """Rename the bodies of look-alike objects (one size) after the robot's belief of them.

        Objects of one size are one to anyone looking, so which of their bodies is "object i" is
        a name, and the robot's perception gives it: the body nearest the believed pose of i (one
        assignment per size; NaN rows keep their names). Nothing moves; the per-move judge and the
        verdict then speak of the objects the robot moved.
        """
        from scipy.optimize import linear_sum_assignment

        poses = self.poses()
        _, group = np.unique(self.sizes, axis=0, return_inverse=True)
        group = group.ravel()
        order = np.arange(len(self.body_ids))
        for g in np.unique(group):
            members = np.flatnonzero((group == g) & ~np.isnan(believed).any(axis=1))
            if len(members) < 2:
                continue
            cost = np.linalg.norm(np.asarray(believed)[members][:, None] - poses[members][None], axis=2)
            rows, cols = linear_sum_assignment(cost)
            order[members[rows]] = members[cols]
        if (order != np.arange(len(order))).any():
            self.body_ids = [self.body_ids[k] for k in order]
            self.object_of = {body: i for i, body in enumerate(self.body_ids)}

    # --- physics ----------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
        self.steps += n

    def settle(self, steps: int | None = None) -> None:
        """Let gravity act for `steps` (default cfg.settle_steps) physics steps."""
        self.step(self.cfg.settle_steps if steps is None else steps)
