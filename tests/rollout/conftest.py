"""Shared set-up of the rollout tests: a quiet config and a tiny trained run."""

from __future__ import annotations

from pathlib import Path

import pytest

from pantry.cli.app import compose_config, to_schema
from pantry.config import RolloutConfig
from pantry.dataset import write_dataset
from pantry.train.loop import train
from tests.conftest import generate_config

TRAIN_WIDTH = 0.9  # the run's table differs from conf/world/table.yaml: rollouts must take the run's


def rollout_config(*overrides: str) -> RolloutConfig:
    """The typed `pantry rollout` config for `overrides`, quiet."""
    return to_schema(compose_config("rollout", ["progress=false", *overrides]))


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory) -> Path:
    """A gnn trained for 5 epochs on 200 states of 5 objects on a 0.9 m wide table (a few seconds)."""
    root = tmp_path_factory.mktemp("trained")
    data = root / "data"
    write_dataset(data, generate_config("n_graphs=200", "seed=5", f"world.width={TRAIN_WIDTH}"))
    run = root / "run"
    cfg = to_schema(
        compose_config("train", [f"data={data}", f"out={run}", "epochs=5", "model=gnn", "progress=false"])
    )
    train(cfg)
    return run
