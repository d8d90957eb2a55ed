"""The installed `pantry` command: stages, config help, generate, sweeps and user errors."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from pantry import keys
from pantry.dataset import read_info, read_tables
from pantry.errors import PantryError
from tests.warm import WARM, pantry

ROOT = Path(__file__).resolve().parents[2]


def test_help_lists_every_stage() -> None:
    result = pantry("--help")
    assert result.returncode == 0
    for stage in ("generate", "train", "evaluate", "rollout", "replay", "report", "reproduce"):
        assert stage in result.stdout


def test_stage_help_shows_its_config() -> None:
    result = pantry("generate", "--help")
    assert result.returncode == 0, result.stderr
    assert "n_objects: 5" in result.stdout and "gripper_clearance" in result.stdout


def test_generate_from_another_directory(tmp_path) -> None:
    # from a folder inside the checkout and from one outside it
    for cwd in (ROOT / "tests", tmp_path):
        out = tmp_path / f"ds_{cwd.name}"
        result = pantry("generate", "n_graphs=30", "progress=false", f"out={out}", cwd=cwd)
        assert result.returncode == 0, result.stderr
        assert str(out) in result.stdout and "labels:" in result.stdout
        assert read_info(out)["counts"]["graphs"] == 30


def test_multirun_sweep_writes_one_dataset_per_job(tmp_path) -> None:
    result = pantry(
        "generate", "-m", "n_objects=1,3", "n_graphs=20", "progress=false", f"out={tmp_path}/n${{n_objects}}"
    )
    assert result.returncode == 0, result.stderr
    assert read_info(tmp_path / "n1")["config"]["n_objects"] == 1
    assert read_info(tmp_path / "n3")["config"]["n_objects"] == 3
    # the sweep's record sits beside its runs, in a folder of its own
    (record,) = tmp_path.glob("sweeps/*/multirun.yaml")
    assert "n_objects=1,3" in record.read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["n_objects=0"], "n_objects must be >= 1, got 0"),
        (["n_objects=abc"], "could not be converted to Integer"),
        (["world/objects=cubes", "world.objects.small_cube=[0.04,-0.04,0.04]"], "three sizes > 0"),
        (
            ["world.width=0.2", "world.depth=0.2", "n_objects=40", "world.max_attempts=100"],
            "too small for 40 objects",
        ),
        (["no_such_key=1"], "no_such_key"),
        (["world/objects=nope"], "world/objects=nope: no such option"),
    ],
)
def test_bad_input_gets_one_line_and_nonzero_exit(tmp_path, args, message) -> None:
    result = pantry("generate", "progress=false", "n_graphs=5", f"out={tmp_path}/ds", *args)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pantry generate: error:"), result.stderr
    assert message in lines[0]
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "ds").exists()


def test_unwritable_out(tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = pantry("generate", "n_graphs=5", "progress=false", f"out={blocker}/ds")
    assert result.returncode != 0 and "cannot create" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_existing_dataset_is_kept_unless_overwrite(tmp_path) -> None:
    out = tmp_path / "ds"
    assert pantry("generate", "n_graphs=10", "progress=false", f"out={out}").returncode == 0
    before = (out / keys.NODES_FILE).read_bytes()
    again = pantry("generate", "n_graphs=10", "progress=false", f"out={out}")
    assert again.returncode == 0 and "up to date" in again.stdout
    clash = pantry("generate", "n_graphs=10", "seed=1", "progress=false", f"out={out}")
    assert clash.returncode != 0 and "overwrite=true" in clash.stderr
    assert (out / keys.NODES_FILE).read_bytes() == before
    replaced = pantry("generate", "n_graphs=10", "seed=1", "overwrite=true", "progress=false", f"out={out}")
    assert replaced.returncode == 0 and read_info(out)["seed"] == 1


def test_killed_run_leaves_nothing_that_reads_as_a_dataset(tmp_path) -> None:
    out = tmp_path / "ds"
    proc = WARM.start("generate", "n_objects=15", "n_graphs=20000", "progress=false", f"out={out}")
    # no deadline: the staging folder appears, or the run ended without one (the assert below)
    while not list(tmp_path.glob(".ds.pantry-staging")) and not _ended(proc.pid):
        time.sleep(0.05)
    time.sleep(0.5)  # well into generation
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the run ended before it was killed"
    assert list(tmp_path.glob(".ds.pantry-staging")), "the run should have been writing"
    with pytest.raises(PantryError):
        read_tables(out)
    result = pantry("generate", "n_graphs=20", "progress=false", f"out={out}")
    assert result.returncode == 0, result.stderr
    assert read_tables(out)[1].num_rows == 20
    assert not list(tmp_path.glob(".ds.pantry-staging"))  # the next run cleared the leftovers


def _ended(pid: int) -> bool:
    """Whether process `pid` has exited (a zombie counts: it runs no more)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-m", "n_objects=1,0"], "n_objects must be >= 1, got 0"),
        (["-m", "world/objects=ycb,nope"], "world/objects=nope: no such option"),
        (["--cfg", "job", "n_objects=x"], "could not be converted to Integer"),
    ],
)
def test_sweeps_and_hydra_flags_check_every_value_first(tmp_path, args, message) -> None:
    result = pantry("generate", "n_graphs=5", "progress=false", f"out={tmp_path}/n${{n_objects}}", *args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not list(tmp_path.iterdir())  # nothing ran: the sweep was refused before its first job
