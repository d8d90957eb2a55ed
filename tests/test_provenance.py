"""Provenance: every artifact names the command, its overrides, the experiment and the code that made it.

The git facts are checked against git itself (in scratch repositories, and against the checkout
the tests run from); the pantry version against pyproject.toml.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

from pantry import keys, provenance
from pantry.cli.main import main
from pantry.rollout.logs.rollout_log import read_rollout_log

ROOT = Path(__file__).resolve().parents[1]
VERSION = re.search(r'^version = "([^"]+)"', (ROOT / "pyproject.toml").read_text(), re.M).group(1)
GIT_ENV = {
    "GIT_AUTHOR_NAME": "t",
    "GIT_AUTHOR_EMAIL": "t@t",
    "GIT_COMMITTER_NAME": "t",
    "GIT_COMMITTER_EMAIL": "t@t",
}


def git(path: Path, *args: str) -> str:
    result = subprocess.run(
        ["git", "-C", str(path), *args], capture_output=True, text=True, check=True, env=os.environ | GIT_ENV
    )
    return result.stdout.strip()


def asked_anew() -> dict:
    """git_state asks git once per process; each check here is a new state of the checkout."""
    provenance._git_state.cache_clear()
    return provenance.git_state()


def forget_git_state() -> None:
    """pantry asks git once per process and keeps the answer: drop it."""
    cached = getattr(provenance, "_git_state", None)
    if cached is not None and hasattr(cached, "cache_clear"):
        cached.cache_clear()


def state() -> dict:
    """provenance.git_state() asked afresh."""
    forget_git_state()
    return provenance.git_state()


@pytest.fixture
def fresh_git_state():
    """No git answer about a scratch repository outlives the test that made it."""
    forget_git_state()
    yield
    forget_git_state()


def test_git_state_is_the_commit_and_whether_the_code_changed(tmp_path, monkeypatch, fresh_git_state) -> None:
    repo = tmp_path / "checkout"
    (repo / "pantry").mkdir(parents=True)
    (repo / "conf").mkdir()
    (repo / "pantry" / "x.py").write_text("x = 1\n")
    (repo / "conf" / "a.yaml").write_text("a: 1\n")
    (repo / "dvc.lock").write_text("schema: '2.0'\n")
    monkeypatch.setattr(provenance, "_checkout", lambda: repo)
    git(repo, "init", "-q")
    # a repository without a commit: no commit to name, and the code is not what any commit holds
    assert asked_anew() == {"git_commit": None, "git_dirty": True}
    git(repo, "add", "-A")
    git(repo, "commit", "-qm", "one")
    head = git(repo, "rev-parse", "HEAD")
    assert asked_anew() == {"git_commit": head, "git_dirty": False}
    # outputs and the lock file are not code: a new dataset version leaves the code clean
    (repo / "dvc.lock").write_text("schema: '2.0'\nstages: {}\n")
    (repo / "datasets").mkdir()
    (repo / "datasets" / "new.parquet").write_bytes(b"PAR1")
    assert asked_anew() == {"git_commit": head, "git_dirty": False}
    for code in (repo / "pantry" / "x.py", repo / "conf" / "a.yaml"):
        original = code.read_text()
        code.write_text(original + "# edited\n")
        assert asked_anew() == {"git_commit": head, "git_dirty": True}, code
        code.write_text(original)
    monkeypatch.setattr(provenance, "_checkout", lambda: None)  # an installed wheel, no git
    assert asked_anew() == {"git_commit": None, "git_dirty": None}
    provenance._git_state.cache_clear()  # the rest of the process sees its own checkout again


def test_every_stage_records_command_overrides_experiment_and_code(tmp_path, monkeypatch) -> None:
    """generate -> train -> rollout -> report under an experiment: the same facts in each output."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(provenance.INVOCATION_ENV, "")  # restored afterwards: main() records each call
    monkeypatch.setenv(provenance.DVC_EXPERIMENT_ENV, "prov-check")  # as `dvc exp run` sets it
    commands = {
        "generate": ["n_objects=3", "n_graphs=30", "seed=4", "out=data", "progress=false"],
        "train": ["data=data", "epochs=1", "seed=2", "out=sweep/gnn_s2", "progress=false"],
        "rollout": [
            "run=sweep/gnn_s2",
            "policy=masked",
            "n_objects=3",
            "episodes=1",
            "out=sweep/rollout",
            "progress=false",
        ],
        "report": ["sweep=sweep", "out=report"],
    }
    for stage, overrides in commands.items():
        assert main([stage, *overrides]) == 0, stage
    places = {
        "generate": tmp_path / "data" / keys.META_DIR,
        "train": tmp_path / "sweep" / "gnn_s2",
        "rollout": tmp_path / "sweep" / "rollout",
        "report": tmp_path / "report",
    }
    # the code these tests run: the checkout's commit where it is one (CI's fresh clone is clean)
    inside = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    commit = inside.stdout.strip() if inside.returncode == 0 else None
    for stage, folder in places.items():
        made = json.loads((folder / keys.PROVENANCE_FILE).read_text())
        assert made["stage"] == stage and made["overrides"] == commands[stage], stage
        assert made["command"] == " ".join(["pantry", stage, *commands[stage]])
        assert made["experiment"] == "prov-check" and made["pantry_version"] == VERSION
        assert made["git_commit"] == commit
        assert made["git_dirty"] in ((False, True) if commit else (None,))
        if os.environ.get("CI") and commit:
            assert made["git_dirty"] is False
    # the rollout log carries the same facts in its MCAP metadata, as strings
    rollout = json.loads((places["rollout"] / keys.PROVENANCE_FILE).read_text())
    logged = read_rollout_log(places["rollout"] / keys.ROLLOUT_MCAP).provenance
    assert logged["command"] == rollout["command"] and json.loads(logged["overrides"]) == commands["rollout"]
    assert logged["experiment"] == "prov-check" and logged["git_commit"] == (commit or "")
    assert logged["git_dirty"] == ("" if rollout["git_dirty"] is None else str(rollout["git_dirty"]).lower())
    # and REPORT.md prints them: who wrote it, the experiment, the training command
    report = (places["report"] / keys.REPORT_FILE).read_text()
    assert "pantry report sweep=sweep out=report" in report and "experiment: `prov-check`" in report
    assert "pantry train " + " ".join(commands["train"]) in report
    assert (f"commit `{commit[:12]}`" if commit else "no git") in report


@pytest.mark.parametrize("text", ["", "not json", '{"stage": "x"}'])
def test_a_library_call_records_no_command(text, monkeypatch) -> None:
    monkeypatch.setenv(provenance.INVOCATION_ENV, text)
    assert provenance.invocation() == {"stage": "", "overrides": []}
