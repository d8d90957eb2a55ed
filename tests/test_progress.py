"""Progress output: bars only on a terminal, plain lines in logs, tagged lines for parallel jobs."""

from __future__ import annotations

import io

import pytest

from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.progress import Progress, _PrefixedStream, bars_wanted, progress_mode
from pantry.train.loop import train
from tests.conftest import generate_config


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_modes_parse_and_auto_follows_the_terminal() -> None:
    assert [progress_mode(v) for v in (True, False, "True", "auto", "FALSE")] == [
        "true",
        "false",
        "true",
        "auto",
        "false",
    ]
    with pytest.raises(ValueError, match="progress must be one of true, false, auto, got 'sometimes'"):
        progress_mode("sometimes")
    assert bars_wanted("auto", FakeTerminal()) and not bars_wanted("auto", io.StringIO())
    assert bars_wanted("true", io.StringIO()) and not bars_wanted("false", FakeTerminal())


def test_a_log_gets_one_line_per_step_of_every_and_a_last_line() -> None:
    log = io.StringIO()
    with Progress(25, "train gnn s0", "epochs", "auto", every=10, stream=log) as bar:
        for epoch in range(25):
            bar.update(loss=f"{1 / (epoch + 1):.3f}")
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and len(lines) == 3
    assert [line.split(" (")[0] for line in lines] == [
        "train gnn s0: 10/25 epochs loss=0.100",
        "train gnn s0: 20/25 epochs loss=0.050",
        "train gnn s0: 25/25 epochs loss=0.040",
    ]
    silent = io.StringIO()
    with Progress(5, "x", "steps", "false", stream=silent) as bar:
        bar.update(5)
    assert silent.getvalue() == ""


def test_train_in_a_log_writes_plain_lines(tmp_path, capsys) -> None:
    data = tmp_path / "n3"
    write_dataset(data, generate_config("n_graphs=30", "seed=2", "n_objects=3"))
    cfg = compose_config("train", [f"data={data}", f"out={tmp_path / 'run'}", "epochs=20"])
    train(to_schema(cfg))  # progress=auto, and pytest's stderr is not a terminal
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("train gnn s0:")]
    assert "\r" not in err
    assert [line.split(" epochs")[0] for line in lines] == [f"train gnn s0: {n}/20" for n in range(2, 21, 2)]
    assert "test_acc=" in lines[-1]


def test_prefixed_stream_tags_every_line_once() -> None:
    inner = io.StringIO()
    stream = _PrefixedStream(inner, "[job 3] ")
    stream.write("wrote runs/a: ok\nhalf ")
    stream.write("line\n\nlast")
    assert inner.getvalue() == "[job 3] wrote runs/a: ok\n[job 3] half line\n[job 3] \n[job 3] last"
    assert not stream.isatty()
