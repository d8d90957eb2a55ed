"""Rollouts of several policies in one process solve each scene once, and write what they would alone."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from pantry import keys
from pantry.rollout import runner
from pantry.rollout.runner import SceneMemo, rollout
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


def _shipped(memo: SceneMemo) -> SceneMemo:
    """The memo as a worker process receives it (pantry reproduce sends it with each job)."""
    return pickle.loads(pickle.dumps(memo))


def test_shared_scenes_give_the_same_bytes_as_rollouts_alone(trained_run: Path, tmp_path: Path) -> None:
    names = (keys.EPISODES_FILE, keys.ROLLOUT_MCAP, keys.METRICS_JSON)
    alone = {}
    for cfg in _configs(trained_run, tmp_path):
        rollout(cfg)
        alone |= {(cfg.policy.name, name): (Path(cfg.out) / name).read_bytes() for name in names}
    # the same OUT folders again (the config, OUT included, is in the log), now on scenes
    # solved ahead and shipped to each rollout, as reproduce does it
    configs = _configs(trained_run, tmp_path)
    memo = SceneMemo().fill(configs[0])
    for cfg in configs:
        rollout(cfg, _shipped(memo))
    for (policy, name), data in alone.items():
        assert (tmp_path / policy / name).read_bytes() == data, (policy, name)


def test_each_scene_is_solved_once_for_all_policies(
    trained_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    solved: list[bytes] = []
    plain, batch = runner.solve, runner.solve_batch

    def counting(scene, *args, **kwargs):
        solved.append(scene.pos.tobytes())
        return plain(scene, *args, **kwargs)

    def counting_batch(sizes, start, *args, **kwargs):  # the memo solves its scenes side by side
        solved.extend(pos.tobytes() for pos in start)
        return batch(sizes, start, *args, **kwargs)

    monkeypatch.setattr(runner, "solve", counting)
    monkeypatch.setattr(runner, "solve_batch", counting_batch)
    configs = _configs(trained_run, tmp_path, episodes=4)
    memo = SceneMemo().fill(configs[0])
    ahead = len(solved)
    for cfg in configs:
        rollout(cfg, _shipped(memo))
    assert len(set(solved)) == len(solved) == ahead >= 4  # once each, none in the three rollouts
