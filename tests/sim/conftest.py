"""Shared fixtures of the simulator tests: the default configs, composed once."""

from __future__ import annotations

import pytest

from pantry.cli.app import compose_config, to_schema
from pantry.config import RolloutConfig


@pytest.fixture(scope="session")
def rollout_cfg() -> RolloutConfig:
    return to_schema(compose_config("rollout", ["perception=camera", "executor=arm"]))
