"""The replay as a debugging view, read back from the .rrd: correctness colours, both labels,
probability bar charts, the expert's move, errors per episode, the blueprint; and a sweep's
training curves in one recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from rerun.chunk import RrdReader

from pantry import keys
from pantry.cli.replay import main
from pantry.replay.to_rerun import CORRECT_COLOR, EXPERT_COLOR, WRONG_COLOR, save_rrd
from pantry.rollout.records import Episode, EpisodeHeader, Move, Outcome, StepRecord, Table


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "1")


def _episode() -> Episode:
    """Three objects on the table. The expert labels 1 `target`, 0 and 2 `leave`, so it
    would move 1; the model says 0 leave (right), 1 leave (wrong), 2 target (wrong) and
    the policy moves 2."""
    sizes = np.full((3, 3), 0.05)
    start = np.array([[0.1, 0.1, 0.0], [0.3, 0.1, 0.0], [0.5, 0.1, 0.0]])
    goals = np.array([[0.1, 0.4, 0.0], [0.3, 0.4, 0.0], [0.5, 0.1, 0.0]])
    header = EpisodeHeader(0, 0, 3, "gnn", ["a", "b", "c"], sizes, start, goals, Table(0.8, 0.6, 0.3))
    labels = np.array([keys.LEAVE, keys.TARGET, keys.LEAVE])  # expert: move 1 now
    probs = np.array([[0.1, 0.8, 0.1], [0.2, 0.7, 0.1], [0.6, 0.3, 0.1]])  # model: 0 leave, 1 leave, 2 target
    move = Move(2, keys.TARGET, goals[2])  # the policy moves object 2
    step = StepRecord(0, 0, start, labels, probs, move)
    return Episode(header, [step], Outcome(0, False, 1, 2, 0, "step_budget"))


def _by_entity(rrd: Path) -> dict[str, list]:
    found: dict[str, list] = {}
    for chunk in RrdReader(rrd).stream():
        found.setdefault(chunk.entity_path.lstrip("/"), []).append(chunk.to_record_batch())
    return found


def _column(batches: list, suffix: str) -> list:
    for batch in batches:
        for name in batch.schema.names:
            if name.endswith(suffix):
                return batch.column(name).to_pylist()
    raise AssertionError(f"no column ending in {suffix!r}: {[b.schema.names for b in batches]}")


def _rgba8(color) -> int:
    r, g, b, a = (round(255 * c) for c in color)
    return (r << 24) | (g << 16) | (b << 8) | a


def test_objects_are_coloured_by_correctness_with_both_labels(tmp_path: Path) -> None:
    out = tmp_path / "debug.rrd"
    save_rrd([_episode()], out)
    found = _by_entity(out)
    colours = {i: _column(found[f"{keys.ENTITY_OBJECTS}/{i}"], "colors")[0][0] for i in range(3)}
    assert colours == {0: _rgba8(CORRECT_COLOR), 1: _rgba8(WRONG_COLOR), 2: _rgba8(WRONG_COLOR)}
    label = _column(found[f"{keys.ENTITY_OBJECTS}/1"], "labels")[0][0]
    assert "model=leave" in label and "expert=target" in label
    hover = found[f"{keys.ENTITY_OBJECTS}/1"]
    assert _column(hover, "expert")[0] == ["target"] and _column(hover, "model")[0] == ["leave"]
    assert _column(hover, "p_leave")[0] == [0.7]  # the probabilities: in the hover
    # errors: 2 wrong objects at the one step of episode 0
    assert _column(found[f"{keys.ENTITY_ERRORS}/0"], "scalars")[0] == [2.0]


def test_probabilities_are_bar_charts_of_the_moved_and_the_experts_object(tmp_path: Path) -> None:
    out = tmp_path / "debug.rrd"
    save_rrd([_episode()], out)
    found = _by_entity(out)
    chosen = _column(found[keys.ENTITY_PROBS_CHOSEN], "values")[0][0]  # a tensor: shape + buffer
    expert = _column(found[keys.ENTITY_PROBS_EXPERT], "values")[0][0]
    assert chosen["shape"] == [3] and np.allclose(chosen["buffer"], [0.6, 0.3, 0.1])
    assert np.allclose(expert["buffer"], [0.2, 0.7, 0.1])
    # the expert's move (object 1 to its goal) is marked, in its own colour
    mark = found[keys.ENTITY_EXPERT_MOVE]
    assert _column(mark, "colors")[-1] == [_rgba8(EXPERT_COLOR)] and _column(mark, "labels")[-1] == ["expert"]


def _blueprint_strings(rrd: Path) -> set[str]:
    """Every string value the recording's blueprint holds (view classes, names, origins)."""
    reader = RrdReader(rrd)
    (store,) = reader.blueprints()
    found: set[str] = set()
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        for column in batch.columns:
            stack = column.to_pylist()
            while stack:
                value = stack.pop()
                if isinstance(value, list):
                    stack.extend(value)
                elif isinstance(value, str):
                    found.add(value)
    return found


def test_blueprint_has_scene_probabilities_errors_and_log(tmp_path: Path) -> None:
    out = tmp_path / "debug.rrd"
    save_rrd([_episode()], out)
    strings = _blueprint_strings(out)
    assert {"3D", "BarChart", "TimeSeries", "TextLog"} <= strings  # the four kinds of view
    assert {"scene", "wrong labels per step", "moves", "p(class) of the moved object"} <= strings


def test_a_sweep_replays_every_runs_metrics_in_one_recording(tmp_path: Path, capsys) -> None:
    sweep = tmp_path / "sweep"
    for seed in range(3):
        run = sweep / f"gnn_s{seed}"
        run.mkdir(parents=True)
        rows = [
            {"epoch": e, "split": s, "loss": 1.0 / (e + 1), "accuracy": 0.5 + 0.01 * e + 0.001 * seed}
            for e in range(4)
            for s in ("train", "test")
        ]
        pq.write_table(pa.Table.from_pylist(rows), run / keys.METRICS_PARQUET)
    out = tmp_path / "curves.rrd"
    assert main([str(sweep), "--save", str(out)]) == 0
    assert "3 runs" in capsys.readouterr().out
    found = _by_entity(out)
    for seed in range(3):
        path = f"{keys.ENTITY_TRAINING}/gnn_s{seed}/test/accuracy"
        values = [
            v
            for b in found[path]
            for v in b.column(next(n for n in b.schema.names if n.endswith("scalars"))).to_pylist()
        ]
        assert np.allclose(np.ravel(values), [0.5 + 0.01 * e + 0.001 * seed for e in range(4)])
