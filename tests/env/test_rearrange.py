"""`pantry/Rearrange-v0` through Gymnasium itself: its env checker, seeding, the expert's play,
illegal moves as documented, and episodes logged to the MCAP that `pantry replay` reads."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import pantry.env  # noqa: E402,F401  (registers the id)
from pantry import keys  # noqa: E402
from pantry.cli.main import main  # noqa: E402
from pantry.env import RecordMcap  # noqa: E402
from pantry.expert.planner import choose_from  # noqa: E402
from pantry.rollout.logs.rollout_log import read_rollout_log  # noqa: E402


def expert_action(env, info) -> np.ndarray:
    """The expert's move (pantry.expert.planner's rule) from the labels the env reports."""
    scene = env.unwrapped.scene
    node, code = choose_from(scene.pos, scene.goal, info["labels"])
    return np.array([node, 0 if code == keys.TARGET else 1])


def test_gymnasiums_checker_passes_without_warnings() -> None:
    env = gymnasium.make("pantry/Rearrange-v0", n_objects=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning (unbounded box, bad dtype) fails the test
        check_env(env.unwrapped)


def test_the_same_seed_gives_the_same_scene_whatever_ran_before() -> None:
    env = gymnasium.make("pantry/Rearrange-v0", n_objects=5)
    first, _ = env.reset(seed=11)
    env.reset(seed=12)
    env.step(env.action_space.sample())
    again, _ = env.reset(seed=11)
    other, _ = env.reset(seed=12)
    assert all(np.array_equal(first[k], again[k]) for k in first)
    assert not np.array_equal(first["x"], other["x"])


@pytest.mark.parametrize("seed", range(4))
def test_the_experts_moves_solve_the_episode_in_its_step_count(seed) -> None:
    env = gymnasium.make("pantry/Rearrange-v0", n_objects=5, world="table", objects="ycb")
    obs, info = env.reset(seed=seed)
    at_start = int(obs["at_goal"].sum())
    total, steps = 0.0, 0
    while True:
        assert env.observation_space.contains(obs)
        action = expert_action(env, info)
        assert info["action_mask"][tuple(action)]  # the expert never moves illegally
        obs, reward, terminated, truncated, info = env.step(action)
        total, steps = total + reward, steps + 1
        if terminated or truncated:
            break
    assert terminated and not truncated and info["solved"]
    assert steps == info["expert_steps"]  # the expert's own episode (pantry.expert.solve)
    assert obs["at_goal"].all()
    # +1 per object that reaches its goal, -1 per one moved off it, -0.01 per move
    assert total == pytest.approx(5 - at_start - 0.01 * steps)


@pytest.mark.parametrize(("illegal", "ends"), [("terminate", True), ("stay", False)])
def test_an_illegal_move_scores_minus_one_and_moves_nothing(illegal, ends) -> None:
    env = gymnasium.make("pantry/Rearrange-v0", n_objects=6, illegal=illegal)
    for seed in range(50):
        obs, info = env.reset(seed=seed)
        refused = np.argwhere(~info["action_mask"])
        if len(refused):
            break
    action = refused[0]
    after, reward, terminated, truncated, info = env.step(action)
    assert reward == -1.0 and terminated is ends and not truncated
    assert np.array_equal(after["x"], obs["x"])
    assert info["move"]["legal"] is False


def test_random_play_only_legal_by_the_mask_reaches_the_world(tmp_path) -> None:
    env = gymnasium.make("pantry/Rearrange-v0", n_objects=5)
    rng = np.random.default_rng(0)
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            legal = np.argwhere(info["action_mask"])
            # apply_move checks every move with the world's rules: a wrong mask would raise
            obs, _, terminated, truncated, info = env.step(legal[rng.integers(len(legal))])
            assert env.observation_space.contains(obs)
            done = terminated or truncated


def test_episodes_are_logged_to_an_mcap_that_pantry_replays(tmp_path, capsys) -> None:
    path = tmp_path / "episodes.mcap"
    env = RecordMcap(gymnasium.make("pantry/Rearrange-v0", n_objects=4), path)
    played = []
    for seed in (1, 2):
        obs, info = env.reset(seed=seed)
        poses = [env.unwrapped.scene.pos.copy()]
        while True:
            obs, _, terminated, truncated, info = env.step(expert_action(env, info))
            poses.append(env.unwrapped.scene.pos.copy())
            if terminated or truncated:
                break
        played.append(np.stack(poses))
    assert not path.exists()  # whole or not at all: it appears at close
    env.close()
    log = read_rollout_log(path)
    assert [e.header.seed for e in log.episodes] == [1, 2]
    for episode, poses in zip(log.episodes, played):
        assert np.array_equal(np.stack([s.poses for s in episode.steps]), poses)
        assert episode.outcome.success and episode.outcome.reason == "solved"
        assert episode.outcome.steps == len(poses) - 1 == episode.outcome.expert_steps
    assert main(["replay", str(path), "--save", str(tmp_path / "episodes.rrd")]) == 0
    assert "wrote 2 episodes" in capsys.readouterr().out
