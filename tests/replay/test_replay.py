"""`pantry replay`: rollout logs and dataset folders to .rrd files that Rerun verifies."""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import subprocess
import sys
import types
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from pantry import keys
from pantry.cli.replay import main
from pantry.errors import PantryError
from pantry.replay.from_dataset import episodes_from_dataset
from pantry.rollout.logs.rollout_log import RolloutLogWriter
from pantry.rollout.records import Episode, EpisodeHeader, Move, Outcome, StepRecord, Table

RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "1")  # Rerun turns its analytics off on CI


def synthetic_episode(episode: int, n: int, steps: int, with_probs: bool) -> Episode:
    rng = np.random.default_rng(episode)
    sizes = rng.uniform(0.03, 0.2, (n, 3))
    start = np.c_[rng.uniform(0.1, 0.7, (n, 2)), np.zeros(n)]
    goals = np.c_[rng.uniform(0.1, 0.5, (n, 2)), np.zeros(n)]
    header = EpisodeHeader(
        episode,
        episode,
        n,
        "gnn",
        [f"t{i}" for i in range(n)],
        sizes,
        start,
        goals,
        Table(0.8, 0.6, 0.3),
    )
    records, poses = [], start.copy()
    for s in range(steps):
        move = Move(s % n, keys.TARGET, goals[s % n]) if s < steps - 1 else None
        probs = rng.dirichlet(np.ones(3), n) if with_probs else None
        records.append(StepRecord(episode, s, poses.copy(), rng.integers(0, 3, n), probs, move))
        if move is not None:
            poses[move.node] = move.dest
    return Episode(header, records, Outcome(episode, True, steps - 1, steps - 1, 0, "solved"))


EPISODES = [
    synthetic_episode(0, n=5, steps=4, with_probs=True),
    synthetic_episode(1, n=3, steps=5, with_probs=False),
    synthetic_episode(2, n=4, steps=3, with_probs=True),
]


@pytest.fixture
def log_path(tmp_path: Path) -> Path:
    path = tmp_path / "rollouts.mcap"
    with RolloutLogWriter(path, config_yaml="a: 1\n", provenance={}) as log:
        for e in EPISODES:
            log.write_header(e.header)
            for s in e.steps:
                log.write_step(s)
            log.write_outcome(e.outcome)
    return path


def rows(rrd: Path) -> tuple[Counter, Counter, set[str]]:
    """(temporal rows per entity, static rows per entity, timelines) of the recording."""
    temporal, static, timelines = Counter(), Counter(), set()
    for chunk in RrdReader(rrd).stream():
        path = chunk.entity_path.lstrip("/")
        if chunk.is_static:
            static[path] += chunk.num_rows
        else:
            temporal[path] += chunk.num_rows
            timelines |= set(chunk.timeline_names)
    return temporal, static, timelines


def expected_rows(episodes: list[Episode]) -> Counter:
    want: Counter = Counter()
    for e in episodes:
        n = e.header.n_objects
        for i in range(n):  # objects: only what changed (assert_every_step_shown checks them)
            want[f"{keys.ENTITY_GOALS}/{i}"] += 1
        want[keys.ENTITY_MOVE] += 1 + len(e.steps)  # the episode's clear, then arrow or clear
        want[keys.ENTITY_MOVE_LOG] += 1 + sum(s.move is not None for s in e.steps) + 1
        want[keys.ENTITY_EXPERT_MOVE] += 1 + len(e.steps)  # the episode's clear, then mark or clear
        for s in e.steps:
            if s.probs is not None:  # a bar chart or a clear, each step
                want[keys.ENTITY_PROBS_CHOSEN] += 1
                want[keys.ENTITY_PROBS_EXPERT] += 1
                want[f"{keys.ENTITY_ERRORS}/{e.header.episode}"] += 1
    return want


def object_rows(rrd: Path) -> dict[str, list[tuple[int, int, str, object]]]:
    """entity -> (tick, row order, component, value) of every object row, in the order sent."""
    found: dict[str, list] = {}
    order = 0
    for chunk in RrdReader(rrd).stream():
        path = chunk.entity_path.lstrip("/")
        if not path.startswith(f"{keys.ENTITY_OBJECTS}/") or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        ticks = batch.column(keys.TIMELINE_TICK).to_pylist()
        for name in batch.schema.names:
            component = name.rsplit(":", 1)[-1]
            if component in ("translation", "colors", "labels", "half_sizes"):
                for tick, value in zip(ticks, batch.column(name).to_pylist()):
                    found.setdefault(path, []).append((tick, order, component, value))
                    order += 1
    return found


def latest(rows: list, component: str, tick: int) -> object:
    """What Rerun shows of `component` at `tick`: the latest row at or before it (latest-at)."""
    before = [(t, o, v) for t, o, c, v in rows if c == component and t <= tick and v is not None]
    assert before, f"nothing of {component} at tick {tick}"
    return max(before, key=lambda r: (r[0], r[1]))[2]


def assert_every_step_shown(rrd: Path, episodes: list[Episode]) -> None:
    """At every step's tick each object shows at its pose, with its size, in its colour: the
    state reads whole though only what changed was logged."""
    from pantry.replay.to_rerun import CORRECT_COLOR, WRONG_COLOR
    from pantry.rollout.logs.foxglove_scene import box_center, class_color

    def rgba(color) -> int:
        r, g, b, a = (round(255 * c) for c in color)
        return (r << 24) | (g << 16) | (b << 8) | a

    found, tick = object_rows(rrd), 0
    for e in episodes:
        for step in e.steps:
            at = tick + step.step
            for i in range(e.header.n_objects):
                rows = found[f"{keys.ENTITY_OBJECTS}/{i}"]
                want = box_center(step.poses[i], e.header.sizes[i])
                assert np.allclose(latest(rows, "translation", at), want, atol=1e-6)
                assert np.allclose(latest(rows, "half_sizes", at)[0], e.header.sizes[i] / 2, atol=1e-6)
                if step.probs is not None:
                    right = int(np.argmax(step.probs[i])) == int(step.labels[i])
                    color = CORRECT_COLOR if right else WRONG_COLOR
                else:
                    color = class_color(int(step.classes[i]))
                assert latest(rows, "colors", at) == [rgba(color)]
        tick += e.steps[-1].step + 1 + (e.outcome is not None)


def _has_real_reader() -> bool:
    try:
        return hasattr(importlib.import_module("pantry.dataset.reader"), "read_tables")
    except ImportError:
        return False


def verify(rrd: Path) -> None:
    result = subprocess.run(
        [str(RERUN), "rrd", "verify", str(rrd)],
        capture_output=True,
        text=True,
        env={**os.environ, "CI": "1"},
    )
    assert result.returncode == 0, result.stderr


def test_save_writes_a_verified_rrd_with_a_row_per_step_per_object(
    tmp_path: Path, log_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out" / "episodes.rrd"
    assert main([str(log_path), "--save", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    verify(out)
    temporal, static, timelines = rows(out)
    want = expected_rows(EPISODES)
    assert {k: temporal[k] for k in want} == dict(want)
    assert_every_step_shown(out, EPISODES)
    # only what changed: a moved box's transform, not every box at every step
    moves = sum(s.move is not None for e in EPISODES for s in e.steps)
    first = sum(e.header.n_objects for e in EPISODES)
    assert sum(c == "translation" for r in object_rows(out).values() for *_, c, _ in r) <= first + moves
    assert static[keys.ENTITY_TABLE] == 1 and static[keys.ENTITY_STAGING] == 1
    assert {keys.TIMELINE_TICK, keys.TIMELINE_EPISODE, keys.TIMELINE_STEP} <= timelines
    assert RrdReader(out).blueprints()  # the layout travels with the recording
    assert not list(out.parent.glob(".*partial*"))


def test_every_episode_is_reachable_on_the_tick_timeline(tmp_path: Path, log_path: Path) -> None:
    out = tmp_path / "x.rrd"
    main([str(log_path), "--save", str(out)])
    ticks, episodes = [], []
    for chunk in RrdReader(out).stream():
        if chunk.entity_path.lstrip("/") == keys.ENTITY_MOVE:  # a clear or an arrow at every step
            batch = chunk.to_record_batch()
            ticks += batch.column(keys.TIMELINE_TICK).to_pylist()
            episodes += batch.column(keys.TIMELINE_EPISODE).to_pylist()
    assert sorted(set(episodes)) == [0, 1, 2]
    # episode 0: ticks 0-3, outcome 4; episode 1: 5-9, outcome 10; episode 2: 11-13
    assert sorted(set(ticks)) == [0, 1, 2, 3, 5, 6, 7, 8, 9, 11, 12, 13]


def test_without_a_sink_it_saves_beside_the_input(log_path: Path, capsys) -> None:
    assert main([str(log_path)]) == 0
    out = log_path.with_suffix(".rrd")
    assert out.is_file() and str(out) in capsys.readouterr().out
    verify(out)


def test_episode_selects_one_episode(tmp_path: Path, log_path: Path) -> None:
    out = tmp_path / "one.rrd"
    main([str(log_path), "--episode", "1", "--save", str(out)])
    temporal, _, _ = rows(out)
    assert {k for k in temporal if k.startswith("world/objects/")} == {
        "world/objects/0",
        "world/objects/1",
        "world/objects/2",
    }
    assert_every_step_shown(out, [EPISODES[1]])
    assert not any(k.startswith(f"{keys.ENTITY_PROBS}/") for k in temporal)  # 1 has no probs
    assert not any(k.startswith(f"{keys.ENTITY_ERRORS}/") for k in temporal)


def test_an_absent_episode_is_a_user_error(log_path: Path) -> None:
    with pytest.raises(PantryError, match=r"episode 7 is not in .*episodes 0\.\.2"):
        main([str(log_path), "--episode", "7"])


def test_a_truncated_log_replays_its_complete_chunks(tmp_path: Path, log_path, capsys) -> None:
    with open(log_path, "rb") as f:
        last = make_reader(f).get_summary().chunk_indexes[-1]
    cut = tmp_path / "cut.mcap"  # a rollout killed while writing its last episode's chunk
    cut.write_bytes(log_path.read_bytes()[: last.chunk_start_offset + last.chunk_length // 2])
    out = tmp_path / "cut.rrd"
    assert main([str(cut), "--save", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "truncated" in printed and "recovered" in printed
    verify(out)
    temporal, _, _ = rows(out)
    recovered = [e for e in EPISODES if temporal[f"{keys.ENTITY_GOALS}/0"] > e.header.episode]
    assert recovered == EPISODES[:2]
    want = expected_rows(recovered)
    assert {k: temporal[k] for k in want} == dict(want)
    assert_every_step_shown(out, recovered)


def test_bad_inputs_are_user_errors(tmp_path: Path) -> None:
    text = tmp_path / "notes.mcap"
    text.write_text("hello\n")
    for argv, says in [
        ([str(tmp_path / "missing.mcap")], "no such file"),
        ([str(text)], "not an MCAP file"),
        ([str(text), "--save", str(tmp_path / "x.png")], "not an MCAP file"),
    ]:
        with pytest.raises(PantryError, match=says) as err:
            main(argv)
        assert "\n" not in str(err.value)
    assert not (tmp_path / "notes.rrd").exists()


@pytest.mark.skipif(not _has_real_reader(), reason="pantry.dataset.reader.read_tables not yet")
def test_a_folder_that_is_not_a_dataset_is_a_user_error(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(PantryError, match="not a pantry dataset") as err:
        main([str(tmp_path / "empty")])
    assert "\n" not in str(err.value)


def test_save_must_name_an_rrd(tmp_path: Path, log_path: Path) -> None:
    with pytest.raises(PantryError, match=r"\.rrd"):
        main([str(log_path), "--save", str(tmp_path / "x.png")])


# --- dataset folders (DESIGN.md section 4) ---------------------------------------


# The literal column names and types of DESIGN.md section 4, so a renamed key fails here.
NODES = pa.schema(
    [
        ("graph_id", pa.int32()),
        ("episode_id", pa.int32()),
        ("step", pa.int16()),
        ("node", pa.int16()),
        ("object_type", pa.string()),
    ]
    + [(f"{what}_{axis}", pa.float64()) for what in ("size", "pos", "goal") for axis in "xyz"]
    + [("label", pa.int8())]
).with_metadata({keys.SCHEMA_VERSION_KEY: str(keys.SCHEMA_VERSION).encode()})
GRAPHS = pa.schema(
    [
        ("graph_id", pa.int32()),
        ("episode_id", pa.int32()),
        ("step", pa.int16()),
        ("n_objects", pa.int16()),
        ("action_node", pa.int16()),
        ("action_kind", pa.int8()),
    ]
    + [(f"dest_{axis}", pa.float64()) for axis in "xyz"]
).with_metadata({keys.SCHEMA_VERSION_KEY: str(keys.SCHEMA_VERSION).encode()})


def write_dataset(folder: Path) -> tuple[pa.Table, pa.Table, dict]:
    """Two episodes of 2 objects: episode 0 solved in two moves, episode 1 cut after one state."""
    folder.mkdir()
    sizes = [[0.06, 0.158, 0.21], [0.085, 0.085, 0.033]]
    goals = [[0.2, 0.2, 0.0], [0.5, 0.3, 0.0]]
    states = [  # (episode, step, poses, labels, action node, kind, dest)
        (0, 0, [[0.6, 0.4, 0.0], [0.1, 0.1, 0.0]], [0, 0], 0, keys.TARGET, goals[0]),
        (0, 1, [goals[0], [0.1, 0.1, 0.0]], [1, 0], 1, keys.TARGET, goals[1]),
        (1, 0, [[0.3, 0.5, 0.0], [0.7, 0.1, 0.0]], [2, 1], 0, keys.INTERMEDIATE, [0.4, 0.7, 0.0]),
    ]
    nodes: dict[str, list] = {name: [] for name in NODES.names}
    graphs: dict[str, list] = {name: [] for name in GRAPHS.names}
    for graph_id, (episode, step, poses, labels, node, kind, dest) in enumerate(states):
        for i in range(2):
            row = [graph_id, episode, step, i, f"type_{i}", *sizes[i], *poses[i], *goals[i]]
            for name, value in zip(NODES.names, [*row, labels[i]], strict=True):
                nodes[name].append(value)
        row = [graph_id, episode, step, 2, node, kind, *dest]
        for name, value in zip(GRAPHS.names, row, strict=True):
            graphs[name].append(value)
    nodes_t, graphs_t = pa.table(nodes, schema=NODES), pa.table(graphs, schema=GRAPHS)
    info = {
        "schema_version": keys.SCHEMA_VERSION,
        "config": {"world": {"width": 1.0, "depth": 0.5}, "n_objects": 2, "n_graphs": 3},
        "seed": 7,
        "counts": {"n_graphs": 3, "n_episodes": 2, "dropped_scenes": 0},
        "label_histogram": {"target": 3, "leave": 2, "intermediate": 1},
        "package_version": "0.1.0",
    }
    for sub in (keys.NODES_DIR, keys.GRAPHS_DIR, keys.META_DIR):
        (folder / sub).mkdir(parents=True)
    pq.write_table(nodes_t, folder / keys.NODES_FILE)
    pq.write_table(graphs_t, folder / keys.GRAPHS_FILE)
    # the reader checks every file against these digests
    info["sha256"] = {
        n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in (keys.NODES_FILE, keys.GRAPHS_FILE)
    }
    (folder / keys.INFO_FILE).write_text(json.dumps(info))
    return nodes_t, graphs_t, info


def test_dataset_columns_are_the_keys() -> None:
    assert NODES.names == [
        keys.GRAPH_ID,
        keys.EPISODE_ID,
        keys.STEP,
        keys.NODE,
        keys.OBJECT_TYPE,
        *keys.SIZE,
        *keys.POS,
        *keys.GOAL,
        keys.LABEL,
    ]
    assert GRAPHS.names == [
        keys.GRAPH_ID,
        keys.EPISODE_ID,
        keys.STEP,
        keys.N_OBJECTS,
        keys.ACTION_NODE,
        keys.ACTION_KIND,
        *keys.DEST,
    ]


def check_dataset_episodes(episodes: list[Episode]) -> None:
    solved, cut = episodes
    assert solved.header.table == Table(1.0, 0.5, 0.3)  # staging depth falls back to 0.3
    assert solved.header.seed == 7 and solved.header.policy == "expert"
    assert [s.step for s in solved.steps] == [0, 1, 2]  # the solved state is appended
    assert np.array_equal(solved.steps[-1].poses, solved.header.goals)
    assert solved.steps[-1].move is None and list(solved.steps[-1].labels) == [keys.LEAVE] * 2
    assert solved.outcome == Outcome(0, True, 2, 2, 0, "solved")
    assert solved.steps[0].move == Move(0, keys.TARGET, [0.2, 0.2, 0.0])
    assert len(cut.steps) == 1 and cut.outcome is None
    assert cut.steps[0].move.kind == keys.INTERMEDIATE and cut.steps[0].probs is None


def test_dataset_folder_becomes_expert_episodes(tmp_path: Path, monkeypatch) -> None:
    # A stand-in for pantry.dataset.reader.read_tables, so this runs before that module exists.
    tables = write_dataset(tmp_path / "n2")
    fake = types.ModuleType("pantry.dataset.reader")
    fake.read_tables = lambda path: tables  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "pantry.dataset.reader", fake)
    check_dataset_episodes(episodes_from_dataset(tmp_path / "n2"))
    out = tmp_path / "n2.rrd"
    assert main([str(tmp_path / "n2"), "--save", str(out)]) == 0
    verify(out)
    assert_every_step_shown(out, episodes_from_dataset(tmp_path / "n2"))  # 3 states + the solved one


@pytest.mark.skipif(not _has_real_reader(), reason="pantry.dataset.reader.read_tables not yet")
def test_dataset_folder_through_the_real_reader(tmp_path: Path) -> None:
    write_dataset(tmp_path / "n2")
    check_dataset_episodes(episodes_from_dataset(tmp_path / "n2"))


def test_a_grown_table_replays_at_its_grown_size(tmp_path: Path) -> None:
    """world=table_large at 20 objects samples on a work area sqrt(20/10) times the configured
    0.8 x 0.6 m one; replay must draw that table, or the scene's objects fall off its edges."""
    from pantry.dataset import write_dataset as write_pantry_dataset
    from tests.conftest import generate_config

    out = tmp_path / "n20"
    write_pantry_dataset(out, generate_config("world=table_large", "n_objects=20", "n_graphs=20", "seed=3"))
    episodes = episodes_from_dataset(out)
    assert episodes
    for episode in episodes:
        table = episode.header.table
        assert table.width == pytest.approx(0.8 * 2**0.5)  # 1.1314 m
        assert table.depth == pytest.approx(0.6 * 2**0.5)  # 0.8485 m
        assert table.staging_depth == pytest.approx(0.3)  # the strip does not grow
        start = episode.header.start
        assert start[:, 0].max() <= table.width and start[:, 1].max() <= table.depth
    # some object stands beyond the configured 0.8 m, so the old table was really wrong
    assert max(e.header.start[:, 0].max() for e in episodes) > 0.8
