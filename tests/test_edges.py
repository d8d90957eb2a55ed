"""Issue 22's guards that are not about one stage's files: config keys, science, bad values."""

from __future__ import annotations

from pantry.cli.app import compose_config, to_schema
from pantry.reproduce.protocol import train_configs


def test_reproduce_has_the_overwrite_key_and_hands_it_to_every_run() -> None:
    for value in (False, True):
        cfg = to_schema(compose_config("reproduce", ["profile=smoke", f"overwrite={str(value).lower()}"]))
        assert cfg.overwrite is value
        runs = train_configs(cfg, ["datasets/x"])
        assert runs and all(run.overwrite is value for run in runs)
