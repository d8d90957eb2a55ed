"""The DVC pipeline: dvc.yaml parses, and its first stages run under `dvc repro` on tiny params."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pantry.dataset import read_info

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DVC = BIN / "dvc"


def run(args: list[str], cwd: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture
def project(tmp_path) -> tuple[Path, dict]:
    """A scratch git + DVC repo holding pantry's pipeline files, with no analytics."""
    for name in ("dvc.yaml", "params.yaml"):
        shutil.copy(ROOT / name, tmp_path / name)
    for folder in ("conf", "pantry"):
        shutil.copytree(ROOT / folder, tmp_path / folder, ignore=shutil.ignore_patterns("__pycache__"))
    env = os.environ | {
        "DVC_NO_ANALYTICS": "1",
        "PATH": f"{BIN}{os.pathsep}{os.environ['PATH']}",
        "GIT_AUTHOR_NAME": "t",
        "GIT_AUTHOR_EMAIL": "t@t",
        "GIT_COMMITTER_NAME": "t",
        "GIT_COMMITTER_EMAIL": "t@t",
    }
    assert run(["git", "init", "-q"], tmp_path, env).returncode == 0
    assert run([str(DVC), "init", "-q"], tmp_path, env).returncode == 0
    site = tmp_path / ".dvc-site"
    assert run([str(DVC), "config", "core.site_cache_dir", str(site)], tmp_path, env).returncode == 0
    assert run([str(DVC), "config", "core.analytics", "false"], tmp_path, env).returncode == 0
    return tmp_path, env


def test_pipeline_lists_every_stage(project) -> None:
    path, env = project
    result = run([str(DVC), "stage", "list"], path, env)
    assert result.returncode == 0, result.stderr
    names = {line.split()[0] for line in result.stdout.splitlines() if line.strip()}
    assert {"generate", "generate_eval", "train@gnn-0", "evaluate@baseline-9", "report"} <= names


def test_repro_generates_the_training_data_with_its_params(project) -> None:
    path, env = project
    params = yaml.safe_load((path / "params.yaml").read_text())
    params |= {"train_graphs": 20, "eval_objects": "1,2", "eval_graphs": 10}
    (path / "params.yaml").write_text(yaml.safe_dump(params))
    result = run([str(DVC), "repro", "generate", "generate_eval"], path, env)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert read_info(path / "datasets/dvc/train")["counts"]["graphs"] == 20
    assert read_info(path / "datasets/dvc/eval/n2")["config"]["n_objects"] == 2
    assert (path / "dvc.lock").is_file()
    again = run([str(DVC), "repro", "generate"], path, env)
    assert again.returncode == 0 and "didn't change" in again.stdout
