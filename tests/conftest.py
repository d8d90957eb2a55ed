"""Shared test set-up: configs composed the way the command line composes them."""

from __future__ import annotations

import functools
import os

import pytest
from hypothesis import Phase, settings

# No analytics or telemetry from the tools under test.
os.environ.setdefault("DVC_NO_ANALYTICS", "1")
os.environ.setdefault("RERUN_ANALYTICS", "0")
# Rollouts check every move again in the transition (pantry.rollout.runner), so a policy that
# calls an illegal move legal fails loudly here.
os.environ.setdefault("PANTRY_CHECK_MOVES", "1")
# The command line's help and completion snapshots (pantry.cli.fast) stay out of $HOME.
os.environ.setdefault(
    "PANTRY_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".pytest_cache", "pantry")
)
os.environ.setdefault(
    "HYPOTHESIS_STORAGE_DIRECTORY", os.path.join(os.path.dirname(__file__), "..", ".hypothesis")
)


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--runslow", action="store_true", default=False, help="also run tests marked slow")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: pass --runslow to run")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@functools.cache
def generate_config(*overrides: str):
    """The typed `pantry generate` config for `overrides` (cached: composing takes ~50 ms)."""
    from pantry.cli.app import compose_config, to_schema

    return to_schema(compose_config("generate", list(overrides)))


def world_config(catalog: str = "ycb", *overrides: str):
    return generate_config(f"world/objects={catalog}", *overrides).world


# `--hypothesis-profile=fail-fast` reports a property test's first failure without
# shrinking it: for runs that only ask "does any test fail?" (planting bugs by hand).
settings.register_profile("fail-fast", phases=[Phase.explicit, Phase.reuse, Phase.generate])


def pytest_configure(config: pytest.Config) -> None:
    # --runslow multiplies the examples of the property tests that use `examples`
    if config.getoption("--runslow"):
        os.environ["PANTRY_TEST_EXAMPLES_SCALE"] = "10"


def examples(n: int) -> int:
    """`n` hypothesis examples in the fast suite, ten times as many under --runslow."""
    return n * int(os.environ.get("PANTRY_TEST_EXAMPLES_SCALE", "1"))
