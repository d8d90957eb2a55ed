"""pantry merge shards=[datasets/big_shards/0,datasets/big_shards/1] out=datasets/big

Merges the shards written by `pantry generate ... shard=K num_shards=N` into the
dataset that one `pantry generate` without shards writes: the same bytes.
"""

from __future__ import annotations

from omegaconf import DictConfig

from pantry.cli.app import to_schema
from pantry.cli.generate import summary
from pantry.config import MergeConfig
from pantry.dataset.shards import merge_shards


def run(cfg: DictConfig) -> None:
    config: MergeConfig = to_schema(cfg)
    info = merge_shards(config.shards, config.out, config.overwrite)
    print(f"merged {len(config.shards)} shards: {summary(config.out, info)}")
