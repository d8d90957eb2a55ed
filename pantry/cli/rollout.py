"""pantry rollout run=runs/gnn_s0 policy=masked n_objects=15 episodes=100 out=runs/gnn_s0/rollout

Runs a policy closed-loop on fresh scenes and writes OUT/rollouts.mcap (every
episode), OUT/episodes.parquet and OUT/metrics.json.
"""

from __future__ import annotations

from omegaconf import DictConfig

from pantry.cli.app import to_schema
from pantry.config import RolloutConfig
from pantry.errors import PantryError
from pantry.provenance import invocation
from pantry.rollout.runner import rollout

# With run= and world_from_run=true the rollout takes the run's table, catalog and expert, so
# an override of these groups would be dropped without a word: refuse it instead.
_REPLACED_BY_THE_RUN = ("world", "expert")


def check_world_overrides(config: RolloutConfig, overrides: list[str]) -> None:
    """One line for `world.X=` / `world=` / `expert...` given beside a run whose world is used."""
    if not config.run or not config.world_from_run:
        return
    for override in overrides:
        key = override.partition("=")[0].lstrip("+~")
        if key.split(".")[0] in _REPLACED_BY_THE_RUN:
            raise PantryError(
                f"{override} would be ignored: with run= the rollout uses the run's own world and "
                "expert (world_from_run=true); add world_from_run=false to roll out in another world"
            )


def run(cfg: DictConfig) -> None:
    config: RolloutConfig = to_schema(cfg)
    check_world_overrides(config, invocation()["overrides"])
    print(rollout(config).line())
