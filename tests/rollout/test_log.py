"""The MCAP rollout log: round trip, layout, bytes, truncation, bad files, Rerun's importer."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import Writer

from pantry import keys
from pantry.errors import PantryError
from pantry.rollout.logs.rollout_log import (
    SCHEMAS,
    JsonDecoderFactory,
    RolloutLogWriter,
    iter_episodes,
    read_rollout_log,
)
from pantry.rollout.records import Episode, EpisodeHeader, Move, Outcome, StepRecord, Table

CONFIG = "policy: masked\nn_objects: 5\n"
PROVENANCE = {"git_commit": "0123abc", "pantry_version": "0.1.0", "checkpoint": "runs/x/c.pt"}
RERUN = Path(sys.executable).with_name("rerun")
NO_ANALYTICS = {**os.environ, "CI": "1"}  # Rerun turns its analytics off on CI


def synthetic_episode(episode: int, n: int = 5, steps: int = 8, with_probs: bool = True) -> Episode:
    """An episode with a move per state but the last; one illegal move; probs if asked."""
    rng = np.random.default_rng(episode)
    sizes = rng.uniform(0.03, 0.2, (n, 3))
    start = np.c_[rng.uniform(0.1, 0.7, (n, 2)), np.zeros(n)]
    goals = np.c_[rng.uniform(0.1, 0.5, (n, 2)), np.zeros(n)]
    header = EpisodeHeader(
        episode,
        100 + episode,
        n,
        "gnn" if with_probs else "expert",
        [f"type_{i}" for i in range(n)],
        sizes,
        start,
        goals,
        Table(0.8, 0.6, 0.3),
    )
    records, poses = [], start.copy()
    for s in range(steps):
        move = None
        if s < steps - 1:
            kind = keys.TARGET if s % 2 == 0 else keys.INTERMEDIATE
            move = Move(s % n, kind, goals[s % n] if kind == keys.TARGET else [0.4, 0.75, 0.0])
        records.append(
            StepRecord(
                episode,
                s,
                poses.copy(),
                labels=None if s == 3 else rng.integers(0, 3, n),
                probs=rng.dirichlet(np.ones(3), n) if with_probs else None,
                move=move,
                legal=s != 2,
            )
        )
        if move is not None:
            poses[move.node] = move.dest
    outcome = Outcome(episode, False, steps - 1, 6, 1, "step_budget")
    return Episode(header, records, outcome)


def write_log(path: Path, episodes: list[Episode]) -> Path:
    with RolloutLogWriter(path, config_yaml=CONFIG, provenance=PROVENANCE) as log:
        for e in episodes:
            log.write_header(e.header)
            for step in e.steps:
                log.write_step(step)
            if e.outcome is not None:
                log.write_outcome(e.outcome)
    return path


@pytest.fixture
def episodes() -> list[Episode]:
    return [synthetic_episode(0), synthetic_episode(1, n=3, with_probs=False), synthetic_episode(2)]


@pytest.fixture
def log_path(tmp_path: Path, episodes: list[Episode]) -> Path:
    return write_log(tmp_path / "rollouts.mcap", episodes)


def expected_counts(episodes: list[Episode]) -> Counter:
    steps = [s for e in episodes for s in e.steps]
    return Counter(
        {
            keys.TOPIC_EPISODE: len(episodes),
            keys.TOPIC_STATE: len(steps),
            keys.TOPIC_OUTCOME: sum(e.outcome is not None for e in episodes),
            keys.TOPIC_SCENE: len(steps),
            keys.TOPIC_SCENE_GOALS: len(episodes),
        }
    )


def test_round_trip_is_exact(log_path: Path, episodes: list[Episode]) -> None:
    log = read_rollout_log(log_path)
    assert log.episodes == episodes
    assert [s.labels is None for s in log.episodes[0].steps] == [s == 3 for s in range(8)]
    assert log.episodes[1].steps[0].probs is None and log.episodes[0].steps[-1].move is None
    assert log.config_yaml == CONFIG and log.provenance == PROVENANCE
    assert not log.truncated
    assert log.messages == sum(expected_counts(episodes).values())
    assert list(iter_episodes(log_path)) == episodes


def test_topics_and_counts_as_the_mcap_library_sees_them(log_path: Path, episodes) -> None:
    with open(log_path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.id: c.topic for c in summary.channels.values()}
    counts = Counter({topics[c]: n for c, n in summary.statistics.channel_message_counts.items()})
    assert counts == expected_counts(episodes)
    assert summary.statistics.chunk_count == len(episodes)  # one chunk per episode
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert (schema.name, schema.encoding, channel.message_encoding) == (
            SCHEMAS[channel.topic][0],
            "jsonschema",
            "json",
        )


def test_config_is_an_attachment_and_provenance_metadata(log_path: Path) -> None:
    with open(log_path, "rb") as f:
        attachments = list(make_reader(f).iter_attachments())
    with open(log_path, "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert [(a.name, a.data.decode()) for a in attachments] == [(keys.CONFIG_YAML, CONFIG)]
    assert metadata[keys.LOG_METADATA] == PROVENANCE
    assert metadata[keys.LOG_FORMAT_METADATA] == {"format_version": str(keys.LOG_FORMAT_VERSION)}


def test_every_message_is_valid_against_its_json_schema(log_path: Path, episodes) -> None:
    validators: dict[str, jsonschema.Draft202012Validator] = {}
    seen: Counter = Counter()
    steps = [(e, step) for e in episodes for step in e.steps]
    with open(log_path, "rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[JsonDecoderFactory()])
        for schema, channel, _, msg in reader.iter_decoded_messages(log_time_order=False):
            if channel.topic not in validators:
                document = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(document)  # a valid JSON Schema
                validators[channel.topic] = jsonschema.Draft202012Validator(document)
            validators[channel.topic].validate(msg)
            if channel.topic == keys.TOPIC_SCENE:
                check_scene(msg, *steps[seen[keys.TOPIC_SCENE]])
            if channel.topic == keys.TOPIC_SCENE_GOALS:
                check_goals(msg, episodes[seen[keys.TOPIC_SCENE_GOALS]])
            seen[channel.topic] += 1
    assert seen == expected_counts(episodes)


def test_the_outcome_schema_admits_every_reason_an_episode_can_end_with() -> None:
    """A simulated episode ends off_goal, not_found, move_failed or time_budget: its outcome
    message must still validate, and a reason no loop gives must not."""
    from pantry.rollout.logs.messages import OUTCOME_SCHEMA

    validator = jsonschema.Draft202012Validator(OUTCOME_SCHEMA)
    outcome = {"episode": 0, "success": False, "steps": 3, "expert_steps": 2, "illegal_moves": 0}
    for reason in ("solved", "step_budget", "loop", "off_goal", "not_found", "move_failed", "time_budget"):
        validator.validate({**outcome, "reason": reason})
    with pytest.raises(jsonschema.ValidationError):
        validator.validate({**outcome, "reason": "gave_up"})


def _centres(cubes: list[dict]) -> np.ndarray:
    return np.array([[c["pose"]["position"][a] for a in "xyz"] for c in cubes])


def check_scene(scene: dict, episode: Episode, step: StepRecord) -> None:
    """The objects as one entity of cubes in object order, at the step's poses, coloured by class."""
    ids = [e["id"] for e in scene["entities"]]
    assert ids == ["objects", "move"] if step.move is not None else ids == ["objects"]
    assert all(e["frame_id"] == keys.SCENE_FRAME_ID for e in scene["entities"])
    cubes = scene["entities"][0]["cubes"]
    sizes = episode.header.sizes
    assert len(cubes) == episode.header.n_objects
    # centre = footprint centre, bottom face + sz / 2
    assert np.allclose(_centres(cubes), step.poses + np.c_[np.zeros((len(sizes), 2)), sizes[:, 2] / 2])
    assert np.array_equal([[c["size"][a] for a in "xyz"] for c in cubes], sizes)
    classes = step.probs.argmax(axis=1) if step.probs is not None else step.labels
    if classes is not None:  # same class, same colour; colours of different classes differ
        colours = [tuple(c["color"].values()) for c in cubes]
        for i in range(len(cubes)):
            for j in range(len(cubes)):
                assert (colours[i] == colours[j]) == (classes[i] == classes[j])


def check_goals(scene: dict, episode: Episode) -> None:
    """Once per episode: the table, the staging strip behind it, faint goal boxes at the goals."""
    entities = {e["id"]: e for e in scene["entities"]}
    assert set(entities) == {"table", "staging", "goals"}
    table, staging = entities["table"]["cubes"][0], entities["staging"]["cubes"][0]
    t = episode.header.table
    assert (table["size"]["x"], table["size"]["y"]) == (t.width, t.depth)
    assert staging["pose"]["position"]["y"] == pytest.approx(t.depth + t.staging_depth / 2)
    goals = entities["goals"]["cubes"]
    sizes = episode.header.sizes
    assert np.allclose(
        _centres(goals), episode.header.goals + np.c_[np.zeros((len(sizes), 2)), sizes[:, 2] / 2]
    )
    assert all(g["color"]["a"] < 0.5 for g in goals)  # faint
    types = [m["value"] for m in entities["goals"]["metadata"]]
    assert types == episode.header.object_types


def test_scene_arrow_points_from_object_to_destination(log_path: Path, episodes) -> None:
    with open(log_path, "rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[JsonDecoderFactory()])
        scenes = [
            m for _, _, _, m in reader.iter_decoded_messages(topics=[keys.TOPIC_SCENE], log_time_order=False)
        ]
    step = episodes[0].steps[1]
    arrow = next(e for e in scenes[1]["entities"] if e["id"] == "move")["arrows"][0]
    q = arrow["pose"]["orientation"]
    w, v = q["w"], np.array([q["x"], q["y"], q["z"]])
    x_axis = np.array([1.0, 0.0, 0.0])
    direction = x_axis + 2 * w * np.cross(v, x_axis) + 2 * np.cross(v, np.cross(v, x_axis))
    delta = step.move.dest - step.poses[step.move.node]
    assert np.allclose(direction, delta / np.linalg.norm(delta))
    assert arrow["shaft_length"] + arrow["head_length"] == pytest.approx(np.linalg.norm(delta))
    # the last state moves nothing: its update deletes the previous arrow
    assert {"timestamp": scenes[7]["entities"][0]["timestamp"], "type": 0, "id": "move"} in (
        scenes[7]["deletions"]
    )


def test_same_rollout_gives_the_same_bytes(tmp_path: Path, episodes) -> None:
    a = write_log(tmp_path / "a.mcap", episodes).read_bytes()
    b = write_log(tmp_path / "b.mcap", episodes).read_bytes()
    assert a == b


def test_log_times_count_steps_not_the_clock(log_path: Path) -> None:
    with open(log_path, "rb") as f:
        times = [(c.topic, m.log_time) for _, c, m in make_reader(f).iter_messages()]
    states = [t for topic, t in times if topic == keys.TOPIC_STATE]
    # episode 0: steps 0..7, outcome at 8; episode 1 starts at 9
    assert states[:9] == [s * 1_000_000_000 for s in (0, 1, 2, 3, 4, 5, 6, 7, 9)]


def test_a_file_cut_in_half_gives_its_complete_chunks(tmp_path: Path, log_path, episodes) -> None:
    data = log_path.read_bytes()
    with open(log_path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    # Cut inside the middle chunk (the file's head and tail are mostly the schemas).
    middle = chunks[len(chunks) // 2]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: middle.chunk_start_offset + middle.chunk_length // 2])
    log = read_rollout_log(cut)
    assert log.truncated and log.messages > 0
    assert 1 <= len(log.episodes) < len(episodes)
    assert log.episodes == episodes[: len(log.episodes)]
    assert log.messages == sum(expected_counts(log.episodes).values())
    assert log.config_yaml == CONFIG and log.provenance == PROVENANCE


def test_a_file_cut_anywhere_reads_a_prefix_or_says_why_not(tmp_path: Path, log_path, episodes):
    data = log_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    for end in range(0, len(data), 211):
        cut.write_bytes(data[:end])
        try:
            log = read_rollout_log(cut)
        except PantryError as err:
            assert "\n" not in str(err) and str(cut) in str(err)
            continue
        assert log.truncated
        for got, want in zip(log.episodes, episodes, strict=False):
            assert got.header == want.header
            assert got.steps == want.steps[: len(got.steps)]
            assert got.outcome in (None, want.outcome)


def test_long_episodes_split_into_chunks_at_step_boundaries(tmp_path: Path) -> None:
    long = synthetic_episode(0, n=15, steps=200)
    path = write_log(tmp_path / "long.mcap", [long])
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) > 1
    data = path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: chunks[-1].chunk_start_offset + chunks[-1].chunk_length // 2])
    (got,) = read_rollout_log(tmp_path / "cut.mcap").episodes
    assert 0 < len(got.steps) < 200 and got.outcome is None
    assert got.steps == long.steps[: len(got.steps)]  # no step loses its move or probs


KILLED_WRITER = """
import os, sys
sys.path.insert(0, {tests!r})
from test_log import synthetic_episode, CONFIG, PROVENANCE
from pantry.rollout.logs.rollout_log import RolloutLogWriter
log = RolloutLogWriter({path!r}, config_yaml=CONFIG, provenance=PROVENANCE).__enter__()
for e in (synthetic_episode(0), synthetic_episode(1)):
    log.write_header(e.header)
    for s in e.steps:
        log.write_step(s)
    log.write_outcome(e.outcome)
log.write_header(synthetic_episode(2).header)
os._exit(9)  # killed: no close, no rename
"""


def test_a_killed_writer_leaves_a_partial_file_that_reads_back(tmp_path: Path) -> None:
    path = tmp_path / "rollouts.mcap"
    script = KILLED_WRITER.format(tests=str(Path(__file__).parent), path=str(path))
    subprocess.run([sys.executable, "-c", script], check=False)
    assert not path.exists()
    (partial,) = tmp_path.glob(".rollouts.mcap.partial-*")
    log = read_rollout_log(partial)
    assert log.truncated and log.episodes == [synthetic_episode(0), synthetic_episode(1)]


def test_an_exception_keeps_the_partial_log_and_no_final_file(tmp_path: Path, episodes) -> None:
    path = tmp_path / "rollouts.mcap"
    with pytest.raises(RuntimeError), RolloutLogWriter(path, config_yaml="", provenance={}) as log:
        log.write_header(episodes[0].header)
        log.write_step(episodes[0].steps[0])
        raise RuntimeError("policy crashed")
    assert not path.exists()
    (partial,) = tmp_path.glob(".rollouts.mcap.partial-*")
    (got,) = read_rollout_log(partial).episodes
    assert got.steps == episodes[0].steps[:1] and got.outcome is None


def test_writer_refuses_misuse(tmp_path: Path, episodes) -> None:
    e = episodes[0]
    with RolloutLogWriter(tmp_path / "x.mcap", config_yaml="", provenance={}) as log:
        with pytest.raises(ValueError, match="no open header"):
            log.write_step(e.steps[0])
        log.write_header(e.header)
        log.write_step(e.steps[1])
        with pytest.raises(ValueError, match="not after"):
            log.write_step(e.steps[0])
        with pytest.raises(ValueError, match="already written"):
            log.write_header(e.header)
    with pytest.raises(ValueError, match="provenance values must be strings"):
        RolloutLogWriter(tmp_path / "y.mcap", config_yaml="", provenance={"seed": 3})


def write_foreign_mcap(path: Path) -> Path:
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("sensor.Imu", "jsonschema", b'{"type": "object"}')
        channel = writer.register_channel("/imu", "json", schema)
        writer.add_message(channel, log_time=1, data=b'{"ax": 0.1}', publish_time=1)
        writer.finish()
    return path


@pytest.mark.parametrize(
    ("make", "says"),
    [
        (lambda p: p, "no such file"),
        (lambda p: (p.write_text("episode,step\n0,1\n"), p)[1], "not an MCAP file"),
        (lambda p: (p.write_bytes(b""), p)[1], "not an MCAP file"),
        (write_foreign_mcap, "not a pantry rollout log"),
        (lambda p: (p.mkdir(), p)[1], "is a folder"),
    ],
    ids=["missing", "csv", "empty", "foreign-mcap", "folder"],
)
def test_bad_files_raise_one_line_errors(tmp_path: Path, make, says: str) -> None:
    path = make(tmp_path / "input.mcap")
    with pytest.raises(PantryError, match=says) as err:
        read_rollout_log(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_rerun_reads_the_log_with_its_own_mcap_importer(log_path: Path, episodes) -> None:
    import rerun.chunk as rc

    reader = rc.McapReader(log_path)
    info = {c.topic: (c.message_count, c.schema.name) for c in reader.info().channels}
    want = expected_counts(episodes)
    assert info == {topic: (want[topic], SCHEMAS[topic][0]) for topic in SCHEMAS}
    rows: Counter = Counter()
    for chunk in reader.stream():
        if not chunk.is_static:
            rows[chunk.entity_path.lstrip("/")] += chunk.num_rows
    assert rows == Counter({topic.lstrip("/"): n for topic, n in want.items()})


@pytest.mark.skipif(shutil.which(str(RERUN)) is None, reason="the rerun CLI is not installed")
def test_rerun_cli_converts_whole_and_cut_logs(tmp_path: Path, log_path: Path) -> None:
    out = tmp_path / "converted.rrd"
    run = [str(RERUN), "mcap", "convert", str(log_path), "-o", str(out)]
    subprocess.run(run, check=True, capture_output=True, env=NO_ANALYTICS)
    verify = [str(RERUN), "rrd", "verify", str(out)]
    subprocess.run(verify, check=True, capture_output=True, env=NO_ANALYTICS)
    data = log_path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    run = [str(RERUN), "mcap", "convert", "--recover", str(cut), "-o", str(out)]
    subprocess.run(run, check=True, capture_output=True, env=NO_ANALYTICS)
    subprocess.run(verify, check=True, capture_output=True, env=NO_ANALYTICS)
