"""The config schema of `pantry rollout` (registered by `pantry.config` as `rollout_schema`).

This module imports nothing of pantry at load time, so `pantry.config` can import
it at its top without a cycle: `world` and `expert` arrive as plain mappings and
become `WorldConfig` / `ExpertConfig` (with their checks) in `__post_init__`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from omegaconf import OmegaConf

POLICIES = ("expert", "model", "masked", "random")
MODEL_POLICIES = ("model", "masked")  # the policies that need a trained run
DEFAULT_ROOT = "runs"  # where rollouts of no run go


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ValueError(message)


def rollout_root(run: object) -> str:
    """The folder a rollout's default `out` sits in: the run's folder, else `runs`."""
    return str(run) if run else DEFAULT_ROOT


# conf/rollout.yaml's `out` uses it; registering on import means every process that
# knows RolloutConfig (pantry.config imports it) can compose the rollout config.
OmegaConf.register_new_resolver("rollout_root", rollout_root, replace=True)


@dataclass
class PolicyConfig:
    """Who picks the moves (conf/policy/): the expert, a trained run, or chance."""

    name: str = "expert"  # expert | model | masked | random

    def __post_init__(self) -> None:
        _require(self.name in POLICIES, f"policy.name must be one of {POLICIES}, got {self.name!r}")


@dataclass
class RolloutConfig:
    """`pantry rollout`: run a policy closed-loop on fresh scenes and log every episode."""

    run: str = ""  # a `pantry train` output folder; empty is fine for the expert and random policies
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    n_objects: int = 15  # the paper's hardest scenes; the models train on 5
    episodes: int = 100
    seed: int = 2000  # scene k is drawn from default_rng([seed, k]); keep it apart from dataset seeds
    step_budget_factor: int = 3  # an episode ends unsolved after this many moves per object (expert: <= 2)
    out: str = "runs/rollout_expert_n15"
    log: bool = True  # write rollouts.mcap (off only to measure what logging costs)
    progress: bool = True
    threads: int = 1  # torch intra-op threads; one scene at a time runs fastest on one
    # Scenes must match what the model was trained on: with a run, the table, catalog
    # and expert come from its training dataset's info.json; false uses world/expert below.
    world_from_run: bool = True
    max_skip_fraction: float = 0.5  # more scenes without an intermediate pose: the table is too crowded
    world: Any = None  # conf/world/ (-> WorldConfig); replaced by the run's when world_from_run
    expert: Any = None  # conf/expert/ (-> ExpertConfig)

    def __post_init__(self) -> None:
        from pantry.config import ExpertConfig, WorldConfig  # late: pantry.config imports this module

        self.world = _typed(WorldConfig, self.world, "world")
        self.expert = _typed(ExpertConfig, self.expert, "expert")
        name = self.policy.name
        _require(
            bool(self.run) or name not in MODEL_POLICIES,
            f"policy={name} needs run=DIR, a `pantry train` output folder",
        )
        _require(self.n_objects >= 1, f"n_objects must be >= 1, got {self.n_objects!r}")
        _require(self.n_objects <= 1000, f"n_objects must be <= 1000, got {self.n_objects!r}")
        _require(self.episodes >= 1, f"episodes must be >= 1, got {self.episodes!r}")
        _require(self.seed >= 0, f"seed must be >= 0, got {self.seed!r}")
        _require(
            self.step_budget_factor >= 1,
            f"step_budget_factor must be >= 1 (moves per object), got {self.step_budget_factor!r}",
        )
        _require(bool(self.out), "out must name a folder, got an empty string")
        _require(self.threads >= 1, f"threads must be >= 1, got {self.threads!r}")
        _require(
            0 <= self.max_skip_fraction < 1,
            f"max_skip_fraction must be in [0, 1), got {self.max_skip_fraction!r}",
        )
        _require(
            len(self.world.objects) > 0, "world.objects is empty: pick a catalog, e.g. world/objects=ycb"
        )

    @property
    def step_budget(self) -> int:
        """Moves an episode may take before it ends unsolved."""
        return self.step_budget_factor * self.n_objects


def _typed(schema: type, value: Any, name: str) -> Any:
    """`value` (a mapping, an instance or None) as a `schema` instance; ValueError names the key."""
    if isinstance(value, schema):
        return value
    if value is None:
        return schema()
    if OmegaConf.is_config(value):
        value = OmegaConf.to_container(value, resolve=True)
    if not isinstance(value, dict):
        raise ValueError(f"{name} must be a mapping of settings, got {value!r}")
    known = {f.name: f for f in fields(schema)}
    for key, setting in value.items():
        if key not in known:
            raise ValueError(f"{name}.{key} is not a setting; expected one of {sorted(known)}")
        default = known[key].default
        # Untyped here (see the module docstring), so check what Hydra would have checked.
        numeric = isinstance(default, (int, float)) and not isinstance(default, bool)
        if numeric and (isinstance(setting, bool) or not isinstance(setting, (int, float))):
            raise ValueError(f"{name}.{key} must be a number, got {setting!r}")
    return schema(**value)
