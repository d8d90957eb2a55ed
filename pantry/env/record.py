"""Episodes of `pantry/Rearrange-v0` logged to the MCAP that `pantry rollout` writes.

    env = RecordMcap(gymnasium.make("pantry/Rearrange-v0", n_objects=5), "runs/gym/episodes.mcap")
    ... reset / step ...
    env.close()        # the log appears under its name only now, whole
    # pantry replay runs/gym/episodes.mcap --save episodes.rrd

Each episode is a header (the scene), one step per state (its poses, the expert's labels,
the action taken, legal or not), the final state and the outcome: what a rollout's log
holds, read by `pantry.rollout.logs.rollout_log.read_rollout_log`, `pantry replay` and Foxglove.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym

from pantry import __version__
from pantry.rollout import records
from pantry.rollout.logs.rollout_log import RolloutLogWriter


class RecordMcap(gym.Wrapper):
    """Write every episode that runs through the wrapped RearrangeEnv to one MCAP file."""

    def __init__(self, env: gym.Env, path: str | Path, policy: str = "gym") -> None:
        super().__init__(env)
        config = f"env: {env.spec.id if env.spec else type(env.unwrapped).__name__}\n"
        self._writer: RolloutLogWriter | None = RolloutLogWriter(
            path, config_yaml=config, provenance={"source": "gymnasium", "pantry_version": __version__}
        )
        self._writer.__enter__()
        self._policy = policy
        self._episode = -1
        self._illegal = 0
        self._open = False
        self._before: tuple = ()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        scene = self.env.unwrapped.scene
        self._episode += 1
        self._illegal, self._open = 0, True
        t = scene.table
        self._writer.write_header(
            records.EpisodeHeader(
                self._episode, -1 if seed is None else seed, scene.n, self._policy, scene.object_types,
                scene.sizes, scene.pos, scene.goal, records.Table(t.width, t.depth, t.staging_depth),
            )
        )  # fmt: skip
        self._before = (scene.pos.copy(), info["labels"])
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if not self._open:
            return obs, reward, terminated, truncated, info
        pos, labels = self._before
        move = info["move"]
        self._illegal += not move["legal"]
        self._writer.write_step(
            records.StepRecord(
                self._episode, info["steps"] - 1, pos, labels,
                move=records.Move(move["node"], move["kind"], move["dest"]), legal=move["legal"],
            )
        )  # fmt: skip
        self._before = (self.env.unwrapped.scene.pos.copy(), info["labels"])
        if terminated or truncated:
            self._finish(info, terminated)
        return obs, reward, terminated, truncated, info

    def _finish(self, info: dict, terminated: bool) -> None:
        pos, labels = self._before
        if info["move"]["legal"]:  # a refused move left the last state as it was: logged already
            self._writer.write_step(records.StepRecord(self._episode, info["steps"], pos, labels))
        reason = "solved" if info["solved"] else ("illegal_move" if terminated else "step_budget")
        self._writer.write_outcome(
            records.Outcome(
                self._episode,
                bool(info["solved"]),
                info["steps"],
                info["expert_steps"],
                self._illegal,
                reason,
            )
        )
        self._open = False

    def close(self) -> None:
        if self._writer is not None:
            self._writer.__exit__(None, None, None)
            self._writer = None
        super().close()
