"""Help and TAB completion from the snapshot (pantry.cli.fast) against Hydra's own answers,
the snapshot's invalidation, and the one-line hints for typos."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pantry.cli import fast
from pantry.cli.app import print_stage_help, run_stage
from pantry.cli.main import STAGES, main
from pantry.paths import find_config_dir

LINES = [
    "train ", "train ep", "train model=g", "train model.hid", "train hydra/launcher=", "train hydra.run.",
    "train seed=", "train rerun=", "generate world/", "generate world/objects=", "train data=./co",
]  # fmt: skip


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cache")  # one snapshot per stage for the module


@pytest.fixture(autouse=True)
def own_cache(cache, monkeypatch):
    monkeypatch.setenv("PANTRY_CACHE_DIR", str(cache))


def hydra_answer(line: str, capsys, monkeypatch) -> list[str]:
    """What Hydra's own bash completion prints for `pantry <line>`."""
    stage = line.split()[0]
    monkeypatch.setenv("COMP_LINE", line)
    capsys.readouterr()
    run_stage(stage, ["-sc", "query=bash"], lambda cfg: None)
    return sorted(capsys.readouterr().out.split())


@pytest.mark.parametrize("line", LINES)
def test_snapshot_completion_is_hydras(line, capsys, monkeypatch) -> None:
    monkeypatch.chdir(find_config_dir().parent)  # `data=./co` completes files from here
    stage = line.split()[0]
    snapshot = fast.load_snapshot(stage, find_config_dir(), STAGES[stage][1])
    assert fast.complete(line, snapshot) == hydra_answer(line, capsys, monkeypatch)


@pytest.mark.parametrize("line", ["train model=mlp model.", "train -m se", "train +model.args.x=1 ep"])
def test_lines_that_change_the_config_go_to_hydra(line) -> None:
    stage = line.split()[0]
    assert fast.complete(line, fast.load_snapshot(stage, find_config_dir(), STAGES[stage][1])) is None


@pytest.mark.parametrize("stage", ["train", "rollout"])
def test_snapshot_help_is_the_composed_help(stage, capsys) -> None:
    print_stage_help(stage, [], STAGES[stage][1])
    composed = capsys.readouterr().out
    assert main([stage, "--help"]) == 0  # builds the snapshot
    assert main([stage, "--help"]) == 0  # reads it
    assert capsys.readouterr().out == composed + composed


def test_warm_help_and_completion_import_neither_hydra_nor_torch(tmp_path) -> None:
    probe = (
        "import os, sys\n"
        "from pantry.cli.main import main\n"
        "main(['train', '--help'])\n"
        "os.environ['COMP_LINE'] = 'pantry train model=g'\n"
        "main(['-sc', 'query=bash'])\n"
        "print([m for m in ('hydra', 'omegaconf', 'torch', 'pyarrow') if m in sys.modules])\n"
    )
    env = {**os.environ, "PANTRY_CACHE_DIR": str(tmp_path / "cache")}
    run = [sys.executable, "-c", probe]
    cold = subprocess.run(run, capture_output=True, text=True, env=env)
    warm = subprocess.run(run, capture_output=True, text=True, env=env)
    assert cold.returncode == 0 and warm.returncode == 0, cold.stderr + warm.stderr
    assert cold.stdout.splitlines()[-1] != "[]"  # the first call composed with Hydra
    assert warm.stdout.splitlines()[-1] == "[]"
    assert "model=geometric model=gnn" in warm.stdout and warm.stdout.startswith("pantry train: ")


def test_a_changed_config_folder_is_read_afresh(tmp_path, monkeypatch, capsys) -> None:
    conf = tmp_path / "conf"
    shutil.copytree(find_config_dir(), conf)
    monkeypatch.setenv("PANTRY_CONFIG_DIR", str(conf))
    monkeypatch.setenv("COMP_LINE", "pantry train model=my")
    assert main(["-sc", "query=bash"]) == 0
    assert capsys.readouterr().out.strip() == ""
    (conf / "model" / "mynet.yaml").write_text((conf / "model" / "gnn.yaml").read_text())
    assert main(["-sc", "query=bash"]) == 0
    assert capsys.readouterr().out.split() == ["model=mynet"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["trian"], "pantry: error: unknown stage 'trian'; did you mean 'train'?"),
        (
            ["train", "model=gcn"],
            "model=gcn: no such option; did you mean 'gnn'? (model: attention, baseline,",
        ),
        (["train", "epoch=3"], "unknown key 'epoch'; did you mean 'epochs'?"),
        (["train", "model.hiden=3"], "unknown key 'model.hiden'; did you mean 'model.hidden'?"),
        (["generate", "world/objects=ycbb"], "world/objects=ycbb: no such option; did you mean 'ycb'?"),
    ],
)
def test_typos_get_the_nearest_name_in_one_line(argv, message, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
