"""pantry rollout run=runs/gnn_s0 policy=masked n_objects=15 episodes=100 out=runs/gnn_s0/rollout

Runs a policy closed-loop on fresh scenes and writes OUT/rollouts.mcap (every
episode), OUT/episodes.parquet and OUT/metrics.json.
"""

from __future__ import annotations

from omegaconf import DictConfig

from pantry.cli.app import to_schema
from pantry.config import RolloutConfig
from pantry.rollout.runner import rollout


def run(cfg: DictConfig) -> None:
    config: RolloutConfig = to_schema(cfg)
    print(rollout(config).line())
