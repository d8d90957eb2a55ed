"""The `pantry` command line itself: version, per-stage help, shell completion, sweep checks."""

from __future__ import annotations

import importlib.metadata
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.warm import WARM, pantry

PANTRY = str(Path(sys.executable).parent / "pantry")
ROOT = Path(__file__).resolve().parents[2]


def test_version_is_the_installed_distributions() -> None:
    # the one cold start of the installed script itself (every other test runs it warm)
    result = subprocess.run([PANTRY, "--version"], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split()[:2] == ["pantry", importlib.metadata.version("pantry")]
    assert pantry("--version").stdout == result.stdout  # the warm entry point is the same one


@pytest.mark.parametrize(
    ("stage", "listed", "absent"),
    [
        ("generate", ["world", "world/objects", "expert"], ["experiment", "profile", "model", "policy"]),
        ("train", ["model", "experiment"], ["profile", "policy", "expert"]),
        ("rollout", ["policy", "world", "expert"], ["profile", "experiment", "model"]),
        ("reproduce", ["profile", "world"], ["experiment", "policy"]),
    ],
)
def test_stage_help_names_the_stage_and_only_its_groups(stage, listed, absent) -> None:
    result = pantry(stage, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"pantry {stage}: ")
    groups = result.stdout.split("config groups (group=option):\n", 1)[1].split("\n\n", 1)[0]
    names = {line.split()[0] for line in groups.splitlines()}
    assert set(listed) <= names
    assert not names & set(absent)
    assert "--cfg job --resolve" in result.stdout


def test_cfg_job_resolve_prints_the_resolved_out() -> None:
    result = pantry("train", "model=mlp", "seed=7", "--cfg", "job", "--resolve")
    assert result.returncode == 0, result.stderr
    assert "out: runs/mlp_s7" in result.stdout


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
@pytest.mark.parametrize(
    ("line", "expected"),
    [("pantry tr", {"train"}), ("pantry re", {"replay", "report", "reproduce"}),
     ("pantry train model=g", {"model=geometric", "model=gnn"}), ("pantry generate expert=n", {"expert=nearest_free"})],
)  # fmt: skip
def test_bash_completion_through_the_installed_script(line, expected) -> None:
    install = pantry("train", "-sc", "install=bash")
    assert install.returncode == 0, install.stderr
    words = line.split()
    script = (
        f"{install.stdout}\n"
        f"COMP_LINE={line!r}; COMP_WORDS=({line}); COMP_CWORD={len(words) - 1}; "
        f"COMP_POINT={len(line)}; hydra_bash_completion; printf '%s\\n' \"${{COMPREPLY[@]}}\"\n"
    )
    # the script calls `pantry -sc query=bash` itself: a `pantry` on PATH that runs warm
    env = {**os.environ, "PATH": f"{WARM.shim()}{os.pathsep}{os.environ['PATH']}"}
    result = subprocess.run(["bash", "-c", script], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert set(result.stdout.split()) == expected


def test_sweep_sharing_one_out_is_refused_before_any_job(tmp_path) -> None:
    out = tmp_path / "same"
    result = pantry("generate", "-m", "n_objects=1,3", "n_graphs=10", f"out={out}")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "would both write to" in result.stderr
    assert not out.exists()


def test_sweep_declared_by_an_experiment_is_checked_too(tmp_path) -> None:
    # paper_fig6 sweeps model and seed in its own hydra.sweeper.params, not on the command line
    result = pantry("train", "-m", "experiment=paper_fig6", f"out={tmp_path}/one")
    assert result.returncode == 2
    assert "model=gnn seed=0" in result.stderr and "model=gnn seed=1" in result.stderr
    assert not (tmp_path / "one").exists()


def test_a_stacked_sweep_tags_each_result_with_its_own_job(tmp_path) -> None:
    data = tmp_path / "ds"
    assert pantry("generate", "n_objects=3", "n_graphs=30", f"out={data}", "progress=false").returncode == 0
    # split=graph: the seeds' splits have one size, so they train as one stack after the sweep
    result = pantry(
        "train", "-m", f"data={data}", "epochs=1", "seed=0,1", "split=graph", f"out={tmp_path}/g_s${{seed}}",
        "progress=false",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    wrote = [line for line in result.stdout.splitlines() if "wrote" in line]
    assert [line.split("]")[0] + "]" for line in wrote] == ["[job 0]", "[job 1]"]
    assert f"{tmp_path}/g_s0" in wrote[0] and f"{tmp_path}/g_s1" in wrote[1]


def test_job_spans() -> None:
    from pantry.cli.train import job_span

    assert [job_span([3]), job_span([2, 0, 1]), job_span([0, 2, 5])] == [
        "[job 3] ",
        "[jobs 0-2] ",
        "[jobs 0,2,5] ",
    ]
