"""`pantry/Rearrange-v0`: pantry's world as a Gymnasium environment, for RL and search.

    import gymnasium, pantry.env
    env = gymnasium.make("pantry/Rearrange-v0", n_objects=5, world="table")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

An episode is one of pantry's rollout scenes: `n_objects` catalog boxes with start and
goal poses sampled independently (`pantry.world.sample_scene`), resampled until the
expert solves it (as `pantry rollout` does). The world's rules decide every move
(DESIGN.md section 2): the same `move_violation` and transition as the rollouts.

Observation (a Dict of arrays, one row per object, in object order):
    x          (n, 6) float32   pos_x..z, goal_x..z in metres: the paper's node features
    sizes      (n, 3) float32   box extents in metres
    at_goal    (n,)   int8      1 where the object stands at its goal (within GOAL_TOL)
    free       (n,)   int8      1 where it can be grasped (nothing on it, not hemmed in)
    edge_index (2, n(n-1)) int64 the complete graph without self loops, as `to_pyg` gives it

Action: MultiDiscrete([n, 2]), (object, kind): kind 0 moves the object to its goal, kind 1
parks it at the expert's intermediate pose (`expert.intermediate`: the staging strip, or
the nearest free pose). `info["action_mask"]` (n, 2) says which actions are legal now;
`info["labels"]` (n,) holds the expert's label of each object (target, leave,
intermediate: what pantry's models learn), `info["move"]` the move of the last step.

Reward: the change in the number of objects at their goal, minus 0.01 per move; an
illegal move scores -1. Termination: all objects at their goals (`info["solved"]`), or
an illegal move with `illegal="terminate"` (the default, as a pantry rollout ends; with
`illegal="stay"` the state stays and the episode goes on). Truncation: after
`step_budget_factor * n` moves (3n: the expert needs at most 2n).

`reset(seed=s)` gives the same scene for the same seed, whatever ran before.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pantry import keys
from pantry.config import ExpertConfig, WorldConfig
from pantry.dataset.pyg import complete_edge_index
from pantry.expert.intermediate import NoIntermediatePose, intermediate_pose
from pantry.expert.labels import label_state
from pantry.expert.planner import solve
from pantry.world import Scene, apply_move, move_violation, sample_scene

GOAL, PARK = 0, 1  # action kinds; pantry's label codes keys.TARGET and keys.INTERMEDIATE
KIND_CODES = (keys.TARGET, keys.INTERMEDIATE)
STEP_COST = 0.01
ILLEGAL_REWARD = -1.0
MAX_RESAMPLES = 100  # scenes the expert cannot solve (too dense to park) are drawn again


def world_configs(world: str | WorldConfig, objects: str, expert: str | ExpertConfig) -> tuple:
    """(WorldConfig, ExpertConfig) of the named conf/ options, as `pantry rollout world=... ` builds them."""
    if isinstance(world, WorldConfig) and isinstance(expert, ExpertConfig):
        return world, expert
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from pantry.config import find_config_dir, register_configs

    overrides = [f"world/objects={objects}"]
    if isinstance(world, str):
        overrides.append(f"world={world}")
    if isinstance(expert, str):
        overrides.append(f"expert={expert}")
    register_configs()
    GlobalHydra.instance().clear()
    try:  # the generate stage's config: the world and expert groups as the command line has them
        with initialize_config_dir(str(find_config_dir()), version_base="1.3"):
            cfg = OmegaConf.to_object(compose("generate", overrides=overrides))
    finally:
        GlobalHydra.instance().clear()
    return (
        world if isinstance(world, WorldConfig) else cfg.world,
        expert if isinstance(expert, ExpertConfig) else cfg.expert,
    )


class RearrangeEnv(gym.Env):
    """Move stacked boxes to their goals one pick-and-place at a time (see the module doc)."""

    metadata = {"render_modes": ["ansi"], "render_fps": 1}

    def __init__(
        self,
        n_objects: int = 5,
        world: str | WorldConfig = "table",
        objects: str = "ycb",
        expert: str | ExpertConfig = "staging",
        step_budget_factor: int = 3,
        illegal: str = "terminate",
        render_mode: str | None = None,
    ) -> None:
        if not 1 <= n_objects <= 100:
            raise ValueError(f"n_objects must be in 1..100, got {n_objects!r}")
        if illegal not in ("terminate", "stay"):
            raise ValueError(f"illegal must be 'terminate' or 'stay', got {illegal!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.n = n_objects
        self.world, self.expert = world_configs(world, objects, expert)
        self.budget = step_budget_factor * n_objects
        self.illegal = illegal
        self.render_mode = render_mode
        n, edges = n_objects, complete_edge_index(n_objects)
        # Bounds the world never leaves: footprints on the table (work area and staging strip),
        # stacks of at most max_levels of the catalog's tallest box.
        sized = self.world.sized_for(n)
        extents = np.array(list(sized.objects.values()), dtype=np.float64).reshape(-1, 3)
        top = float(sized.max_levels * extents[:, 2].max())
        high = np.array([sized.width, sized.depth + sized.staging_depth, top] * 2, dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "x": spaces.Box(np.zeros((n, 6), np.float32), np.tile(high, (n, 1)), (n, 6), np.float32),
                "sizes": spaces.Box(0.0, float(extents.max()), (n, 3), np.float32),
                "at_goal": spaces.MultiBinary(n),
                "free": spaces.MultiBinary(n),
                "edge_index": spaces.Box(0, max(n - 1, 0), edges.shape, np.int64),
            }
        )
        self.action_space = spaces.MultiDiscrete([n, 2])
        self._edges = edges
        self.scene: Scene | None = None
        self.expert_steps = 0
        self.steps = 0
        self._dests: list[list[np.ndarray | None]] = []

    # ---- the world ----

    def _sample(self) -> None:
        for _ in range(MAX_RESAMPLES):
            scene = sample_scene(self.np_random, self.n, self.world)
            try:
                self.expert_steps = len(solve(scene, self.expert.intermediate, self.expert.grid_step))
            except NoIntermediatePose:
                continue
            self.scene = scene
            return
        raise RuntimeError(
            f"no solvable scene of {self.n} objects in {MAX_RESAMPLES} draws: the table is too full"
        )

    def _destinations(self) -> list[list[np.ndarray | None]]:
        """Per object, the pose each kind of action would move it to, None where illegal."""
        scene = self.scene
        free = scene.free()
        at_goal = scene.at_goal()
        out: list[list[np.ndarray | None]] = []
        for i in range(scene.n):
            goal = (
                scene.goal[i] if not at_goal[i] and move_violation(scene, i, scene.goal[i]) is None else None
            )
            park = None
            if free[i]:
                try:
                    pose = intermediate_pose(scene, i, self.expert.intermediate, self.expert.grid_step)
                    park = pose if move_violation(scene, i, pose) is None else None
                except NoIntermediatePose:
                    park = None
            out.append([goal, park])
        return out

    def _obs(self) -> dict[str, np.ndarray]:
        s = self.scene
        return {
            "x": np.concatenate([s.pos, s.goal], axis=1).astype(np.float32),
            "sizes": s.sizes.astype(np.float32),
            "at_goal": s.at_goal().astype(np.int8),
            "free": s.free().astype(np.int8),
            "edge_index": self._edges.copy(),
        }

    def _info(self, **extra: Any) -> dict[str, Any]:
        self._dests = self._destinations()
        mask = np.array([[d is not None for d in pair] for pair in self._dests], dtype=bool).reshape(
            self.n, 2
        )
        return {
            "action_mask": mask,
            "labels": label_state(self.scene),  # the expert's label per object (keys.LABEL_NAMES)
            "solved": self.scene.solved(),
            "steps": self.steps,
            "expert_steps": self.expert_steps,
            **extra,
        }

    # ---- Gymnasium's API ----

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._sample()
        self.steps = 0
        return self._obs(), self._info()

    def step(self, action):
        if self.scene is None:
            raise RuntimeError("call reset() before step()")
        node, kind = (int(a) for a in np.asarray(action).reshape(2))
        if not (0 <= node < self.n and kind in (GOAL, PARK)):
            raise ValueError(f"action must be (object in 0..{self.n - 1}, kind 0 or 1), got {action!r}")
        self.steps += 1
        dest = self._dests[node][kind]
        scene = self.scene
        attempted = dest if dest is not None else (scene.goal[node] if kind == GOAL else scene.pos[node])
        move = {"node": node, "kind": KIND_CODES[kind], "dest": attempted.copy(), "legal": dest is not None}
        if dest is None:  # the world refuses: nothing moves
            terminated = self.illegal == "terminate"
            truncated = not terminated and self.steps >= self.budget
            return self._obs(), ILLEGAL_REWARD, terminated, truncated, self._info(move=move)
        before = int(self.scene.at_goal().sum())
        self.scene = apply_move(self.scene, node, dest)
        reward = float(int(self.scene.at_goal().sum()) - before) - STEP_COST
        terminated = self.scene.solved()
        truncated = not terminated and self.steps >= self.budget
        return self._obs(), reward, terminated, truncated, self._info(move=move)

    def render(self):
        if self.render_mode != "ansi" or self.scene is None:
            return None
        s = self.scene
        rows = [f"step {self.steps}/{self.budget}, {int(s.at_goal().sum())}/{s.n} at goal"]
        for i in range(s.n):
            flag = "goal" if s.at_goal()[i] else ("free" if s.free()[i] else "held")
            rows.append(f"{i:3d} {s.object_types[i]:<16} pos {np.round(s.pos[i], 3)} {flag}")
        return "\n".join(rows)
