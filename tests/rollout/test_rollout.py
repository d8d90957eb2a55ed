"""`pantry rollout`: the policies in the closed loop, and what they leave in OUT."""

from __future__ import annotations

import hashlib
import json
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
import yaml
from mcap.reader import make_reader

from pantry import keys
from pantry.config import ModelConfig
from pantry.errors import PantryError
from pantry.expert import solve
from pantry.rollout.logs.rollout_log import read_rollout_log
from pantry.rollout.policies import ModelScorer
from pantry.rollout.runner import build_policy, rollout
from pantry.rollout.trained_run import TrainedRun
from pantry.train.checkpoint import load_checkpoint, model_from_checkpoint
from pantry.world import Scene, Table, apply_move, move_violation, sample_scene
from tests.conftest import world_config
from tests.rollout.conftest import TRAIN_WIDTH, rollout_config


def run(out: Path, *overrides: str) -> tuple[list[dict], dict]:
    """Roll out with `overrides` into `out`: (episodes.parquet rows, metrics.json)."""
    rollout(rollout_config(f"out={out}", *overrides))
    rows = pq.read_table(out / keys.EPISODES_FILE).to_pylist()
    return rows, json.loads((out / keys.METRICS_JSON).read_text())


@pytest.fixture(scope="module")
def model_rollout(trained_run: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("model") / "n5"
    run(out, f"run={trained_run}", "policy=model", "n_objects=5", "episodes=20")
    return out


@pytest.fixture(scope="module")
def masked_rollout(trained_run: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("masked") / "n8"
    run(out, f"run={trained_run}", "policy=masked", "n_objects=8", "episodes=12")
    return out


@pytest.mark.parametrize("n", [5, 15])
def test_expert_solves_every_episode_in_its_own_steps(n: int, tmp_path: Path) -> None:
    rows, metrics = run(tmp_path, "policy=expert", f"n_objects={n}", "episodes=20")
    assert len(rows) == 20 and all(r["success"] and r["reason"] == "solved" for r in rows)
    assert all(r["steps"] == r["expert_steps"] > 0 for r in rows)
    assert metrics["success_rate"] == 1.0 and metrics["mean_steps_ratio"] == 1.0
    assert metrics["illegal_move_rate"] == 0.0 and "label_accuracy" not in metrics
    # expert_steps is the expert's own episode length on the scene drawn for it
    world = world_config()
    for r in rows[:3]:
        scene = sample_scene(np.random.default_rng([2000, r["scene"]]), n, world)
        assert r["expert_steps"] == len(solve(scene))


def _scene(header, poses: np.ndarray) -> Scene:
    """The world state of a logged episode with the objects at `poses` (default gripper clearance)."""
    t = header.table
    table = Table(t.width, t.depth, t.staging_depth)
    return Scene(header.object_types, header.sizes, poses, header.goals, table)


def _replay(header, steps) -> None:
    """Apply each logged move from the header's start, checking every state is as logged."""
    scene = _scene(header, header.start)
    for step in steps:
        assert np.array_equal(step.poses, scene.pos)  # each state is the previous one plus its move
        if step.move is not None and step.legal:
            scene = apply_move(scene, step.move.node, step.move.dest)


def test_episodes_table_agrees_with_the_log_message_for_message(model_rollout: Path) -> None:
    rows = pq.read_table(model_rollout / keys.EPISODES_FILE).to_pylist()
    log = read_rollout_log(model_rollout / keys.ROLLOUT_MCAP)
    assert not log.truncated and len(log.episodes) == len(rows) == 20
    reasons = Counter(r["reason"] for r in rows)
    assert reasons["illegal_move"] > 0  # a 5-epoch model errs: the refused moves are tested too
    for row, episode in zip(rows, log.episodes, strict=True):
        out = episode.outcome
        assert (row["episode"], row["success"], row["steps"], row["expert_steps"]) == (
            out.episode,
            out.success,
            out.steps,
            out.expert_steps,
        )
        assert (row["illegal_moves"], row["reason"]) == (out.illegal_moves, out.reason)
        assert episode.header.policy == row["policy"] == "model"
        moves = [s for s in episode.steps if s.move is not None]
        assert len(moves) == row["steps"]
        assert sum(not s.legal for s in episode.steps) == row["illegal_moves"] <= 1
        assert all(s.probs is not None and s.labels is not None for s in moves)
        assert all(np.allclose(s.probs.sum(axis=1), 1.0, atol=1e-5) for s in moves)
        _replay(episode.header, episode.steps)
        last = episode.steps[-1]
        if row["reason"] == "illegal_move":  # the refused move is the last record, and it is refused
            assert not last.legal and last.move is not None
            scene = _scene(episode.header, last.poses)
            if last.move.kind == keys.TARGET:
                assert move_violation(scene, last.move.node, last.move.dest) is not None
        else:  # the final state follows, without a move
            assert last.move is None and last.legal
            solved = np.allclose(last.poses, episode.header.goals, atol=1e-6)
            assert solved == row["success"] == (row["reason"] == "solved")


def test_the_log_reads_back_with_the_mcap_library(model_rollout: Path, trained_run: Path) -> None:
    rows = pq.read_table(model_rollout / keys.EPISODES_FILE).to_pylist()
    with open(model_rollout / keys.ROLLOUT_MCAP, "rb") as f:
        reader = make_reader(f)
        messages = [(channel.topic, message.data) for _, channel, message in reader.iter_messages()]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data.decode() for a in reader.iter_attachments()}
    counts = Counter(topic for topic, _ in messages)
    steps = sum(r["steps"] for r in rows)
    states = sum(r["steps"] + (r["reason"] != "illegal_move") for r in rows)  # + the final state
    decoded = [json.loads(data) for topic, data in messages if topic == keys.TOPIC_STATE]
    assert sum(m["move"] is not None for m in decoded) == steps  # every move made, in its state
    assert sum(m["probs"] is not None for m in decoded) == steps  # the final state has no prediction
    assert counts == {
        keys.TOPIC_EPISODE: 20,
        keys.TOPIC_OUTCOME: 20,
        keys.TOPIC_STATE: states,
        keys.TOPIC_SCENE: states,
        keys.TOPIC_SCENE_GOALS: 20,
    }
    provenance = metadata[keys.LOG_METADATA]
    sha = hashlib.sha256((trained_run / keys.CHECKPOINT_FILE).read_bytes()).hexdigest()
    assert provenance["checkpoint_sha256"] == sha
    assert provenance["seed"] == "2000" and provenance["pantry_version"]
    config = yaml.safe_load(attachments[keys.CONFIG_YAML])
    assert config["policy"]["name"] == "model" and config["n_objects"] == 5
    assert config["world"]["width"] == TRAIN_WIDTH  # the run's world, not conf/world/table.yaml


def test_model_rollout_plays_the_world_the_model_learnt(model_rollout: Path) -> None:
    log = read_rollout_log(model_rollout / keys.ROLLOUT_MCAP)
    assert {e.header.table.width for e in log.episodes} == {TRAIN_WIDTH}
    metrics = json.loads((model_rollout / keys.METRICS_JSON).read_text())
    assert 0.3 < metrics["label_accuracy"] <= 1.0
    assert metrics["illegal_move_rate"] == pytest.approx(
        metrics["outcomes"]["illegal_move"] / (metrics["mean_steps"] * metrics["episodes"])
    )


def test_masked_never_makes_an_illegal_move(masked_rollout: Path) -> None:
    rows = pq.read_table(masked_rollout / keys.EPISODES_FILE).to_pylist()
    assert all(r["illegal_moves"] == 0 and r["reason"] != "illegal_move" for r in rows)
    for episode in read_rollout_log(masked_rollout / keys.ROLLOUT_MCAP).episodes:
        header = episode.header
        for step in episode.steps:
            if step.move is None:
                continue
            scene = _scene(header, step.poses)
            assert step.legal and move_violation(scene, step.move.node, step.move.dest) is None
            at_goal = np.allclose(step.poses[step.move.node], header.goals[step.move.node], atol=1e-6)
            assert not (step.move.kind == keys.TARGET and at_goal)  # never a move that does nothing


def test_random_succeeds_sometimes_and_repeats_for_a_seed(tmp_path: Path) -> None:
    rows, metrics = run(tmp_path / "a", "policy=random", "n_objects=4", "episodes=20")
    assert 0 < metrics["success_rate"] < 1
    assert all(r["illegal_moves"] == 0 for r in rows)
    run(tmp_path / "b", "policy=random", "n_objects=4", "episodes=20")
    same = [(tmp_path / d / keys.EPISODES_FILE).read_bytes() for d in ("a", "b")]
    assert same[0] == same[1]
    other, _ = run(tmp_path / "c", "policy=random", "n_objects=4", "episodes=20", "seed=7")
    assert [r["steps"] for r in other] != [r["steps"] for r in rows]


def test_same_config_and_seed_give_the_same_bytes(trained_run: Path, model_rollout: Path, tmp_path) -> None:
    # The fixture rolled out these very settings into another folder.
    rows, _ = run(tmp_path, f"run={trained_run}", "policy=model", "n_objects=5", "episodes=20")
    assert (tmp_path / keys.EPISODES_FILE).read_bytes() == (model_rollout / keys.EPISODES_FILE).read_bytes()
    first = (tmp_path / keys.ROLLOUT_MCAP).read_bytes()
    # log_start=now read the clock once and recorded it: that config reproduces the bytes
    recorded = yaml.safe_load(read_rollout_log(tmp_path / keys.ROLLOUT_MCAP).config_yaml)["log_start"]
    run(tmp_path, f"run={trained_run}", "policy=model", "n_objects=5", "episodes=20", f"log_start={recorded}")
    assert (tmp_path / keys.ROLLOUT_MCAP).read_bytes() == first


def test_log_times_start_at_the_wall_clock_and_step_as_configured(trained_run: Path, tmp_path) -> None:
    before = time.time_ns()
    run(tmp_path / "now", "policy=expert", "n_objects=3", "episodes=2")
    with open(tmp_path / "now" / keys.ROLLOUT_MCAP, "rb") as handle:
        first = min(m.log_time for _, _, m in make_reader(handle).iter_messages())
    assert before <= first <= time.time_ns()
    run(
        tmp_path / "fixed",
        "policy=expert",
        "n_objects=3",
        "episodes=2",
        "log_start=2026-03-01T12:00:00",
        "log_step_seconds=0.5",
    )
    with open(tmp_path / "fixed" / keys.ROLLOUT_MCAP, "rb") as handle:
        states = [
            m.log_time for _, c, m in make_reader(handle).iter_messages() if c.topic == keys.TOPIC_STATE
        ]
    start = 1772366400 * 10**9  # 2026-03-01 12:00:00 UTC
    assert states[0] == start and states[1] - states[0] == 500_000_000


def test_every_policy_meets_the_same_scenes(trained_run: Path, model_rollout: Path, tmp_path: Path) -> None:
    run(tmp_path, f"run={trained_run}", "policy=expert", "n_objects=5", "episodes=20")
    expert = read_rollout_log(tmp_path / keys.ROLLOUT_MCAP).episodes
    model = read_rollout_log(model_rollout / keys.ROLLOUT_MCAP).episodes
    for a, b in zip(expert, model, strict=True):
        assert a.header.episode == b.header.episode
        assert a.header.object_types == b.header.object_types
        for name in ("sizes", "start", "goals"):
            assert np.array_equal(getattr(a.header, name), getattr(b.header, name))
    # and the first episodes are scenes 0, 1, ... of the seed (none of these is skipped)
    assert pq.read_table(tmp_path / keys.EPISODES_FILE).column("scene").to_pylist() == list(range(20))


def test_log_false_writes_the_same_episodes_without_a_log(trained_run: Path, masked_rollout: Path, tmp_path):
    overrides = (f"run={trained_run}", "policy=masked", "n_objects=8", "episodes=12", "log=false")
    rows, metrics = run(tmp_path, *overrides)
    made = json.loads((tmp_path / keys.PROVENANCE_FILE).read_text())
    assert not (tmp_path / keys.ROLLOUT_MCAP).exists() and made["inputs"]["log"] is None
    assert rows == pq.read_table(masked_rollout / keys.EPISODES_FILE).to_pylist()


def test_model_scorer_reuses_its_buffer_and_matches_the_plain_forward(trained_run: Path) -> None:
    model = model_from_checkpoint(load_checkpoint(trained_run))
    scorer = ModelScorer(model, include_sizes=False)
    world = world_config()
    for k in range(3):
        scene = sample_scene(np.random.default_rng([3, k]), 6, world)
        scorer.reset(scene)
        for pos in (scene.pos, scene.goal, scene.pos):  # a later call must see the new poses
            x = torch.cat([torch.from_numpy(pos).float(), torch.from_numpy(scene.goal).float()], dim=1)
            with torch.no_grad():
                expected = torch.softmax(model(x, torch.zeros(6, dtype=torch.int64), 1), dim=1).numpy()
            assert np.allclose(scorer.probabilities(pos), expected, atol=1e-6)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["policy=model"], "policy=model needs run=DIR"),
        (["policy=masked"], "policy=masked needs run=DIR"),
        (["n_objects=0"], "n_objects must be >= 1, got 0"),
        (["episodes=0"], "episodes must be in 1..1000000, got 0"),
        (["step_budget_factor=0"], "step_budget_factor must be >= 1"),
        (["policy=greedy"], r"policy=greedy: no such option \(policy: expert, .*masked"),
        (["world.width=wide"], "Value 'wide' of type 'str' could not be converted to Float"),
    ],
)
def test_bad_config_gets_one_line(overrides: list[str], message: str) -> None:
    with pytest.raises(PantryError, match=message) as info:
        rollout(rollout_config(*overrides))
    assert "\n" not in str(info.value)


def test_bad_run_folders_get_one_line(tmp_path: Path, trained_run: Path) -> None:
    missing = tmp_path / "no_such_run"
    with pytest.raises(PantryError, match=r"run '.*no_such_run' does not exist"):
        rollout(rollout_config(f"run={missing}", "policy=model", f"out={tmp_path / 'o'}"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(PantryError, match="not a finished pantry train output"):
        rollout(rollout_config(f"run={tmp_path / 'empty'}", "policy=masked", f"out={tmp_path / 'o'}"))
    with pytest.raises(PantryError, match="holds a pantry train output"):  # would replace the run's files
        rollout(rollout_config(f"run={trained_run}", "policy=masked", f"out={trained_run}"))
    assert not (tmp_path / "o").exists()


def test_an_mlp_plans_only_its_own_object_count(trained_run: Path) -> None:
    mlp = TrainedRun(trained_run, torch.nn.Identity(), ModelConfig(name="mlp", n_objects=5), "0" * 64, [])
    with pytest.raises(PantryError, match="mlp built for exactly 5 objects; it cannot plan .* n_objects=15"):
        build_policy(rollout_config(f"run={trained_run}", "policy=masked"), mlp)
    assert (
        build_policy(rollout_config(f"run={trained_run}", "policy=masked", "n_objects=5"), mlp).name
        == "masked"
    )


def test_default_out_sits_in_the_run_or_under_runs(trained_run: Path) -> None:
    assert rollout_config(f"run={trained_run}", "policy=masked").out == f"{trained_run}/rollout_masked_n15"
    assert rollout_config("policy=random", "n_objects=5").out == "runs/rollout_random_n5"
