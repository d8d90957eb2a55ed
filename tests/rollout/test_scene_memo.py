"""Rollouts of several policies in one process solve each scene once, and write what they would alone."""

from __future__ import annotations

from pathlib import Path

import pytest

from pantry import keys
from pantry.rollout import runner
from pantry.rollout.runner import rollout, rollout_many
from tests.rollout.conftest import rollout_config

POLICIES = ("expert", "masked", "random")


def _configs(trained_run: Path, root: Path, n: int = 5, episodes: int = 4) -> list:
    return [
        rollout_config(
            f"run={trained_run}",
            f"policy={policy}",
            f"n_objects={n}",
            f"episodes={episodes}",
            f"out={root / policy}",
            "log_start=0",
            "overwrite=true",
        )
        for policy in POLICIES
    ]


def test_shared_scenes_give_the_same_bytes_as_rollouts_alone(trained_run: Path, tmp_path: Path) -> None:
    names = (keys.EPISODES_FILE, keys.ROLLOUT_MCAP, keys.METRICS_JSON)
    alone = {}
    for cfg in _configs(trained_run, tmp_path):
        rollout(cfg)
        alone |= {(cfg.policy.name, name): (Path(cfg.out) / name).read_bytes() for name in names}
    # the same OUT folders again (the config, OUT included, is in the log), now sharing scenes
    rollout_many(_configs(trained_run, tmp_path))
    for (policy, name), data in alone.items():
        assert (tmp_path / policy / name).read_bytes() == data, (policy, name)


def test_each_scene_is_solved_once_for_all_policies(
    trained_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    solved: list[tuple] = []
    plain = runner.solve

    def counting(scene, *args, **kwargs):
        solved.append(scene.pos.tobytes())
        return plain(scene, *args, **kwargs)

    monkeypatch.setattr(runner, "solve", counting)
    rollout_many(_configs(trained_run, tmp_path, episodes=4))
    assert len(solved) == len(set(solved)) >= 4  # each scene once, though three policies met it
