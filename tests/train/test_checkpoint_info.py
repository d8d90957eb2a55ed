"""A checkpoint read without torch (pantry.train.checkpoint_info) against torch.load's reading of it."""

from __future__ import annotations

import io
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import torch

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import write_dataset
from pantry.errors import PantryError
from pantry.train.checkpoint import load_checkpoint, save_checkpoint
from pantry.train.checkpoint_info import TensorStub, read_checkpoint_info
from pantry.train.loop import train
from tests.conftest import generate_config

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("info")
    write_dataset(root / "data", generate_config("n_graphs=20", "seed=5"))
    out = root / "run"
    overrides = [f"data={root / 'data'}", f"out={out}", "epochs=2", "progress=false"]
    train(to_schema(compose_config("train", overrides)))
    return out


def _same(info, loaded) -> None:
    if isinstance(loaded, torch.Tensor):
        assert isinstance(info, TensorStub) and info.shape == tuple(loaded.shape)
    elif isinstance(loaded, dict):
        assert list(info) == list(loaded) and type(info) is type(loaded)
        for key in loaded:
            _same(info[key], loaded[key])
    elif isinstance(loaded, (list, tuple)):
        assert type(info) is type(loaded) and len(info) == len(loaded)
        for a, b in zip(info, loaded, strict=True):
            _same(a, b)
    else:
        assert info == loaded and type(info) is type(loaded)


def test_fields_are_torch_loads_with_tensors_as_stubs(run: Path) -> None:
    info = read_checkpoint_info(run)
    _same(info, load_checkpoint(run))
    assert info["config"]["model"]["name"] == "gnn" and info["split_sizes"]["train"] > 0


def _rewritten(run: Path, tmp_path: Path, spoil) -> Path:
    payload = load_checkpoint(run)
    spoil(payload)
    out = tmp_path / "bad"
    out.mkdir()
    save_checkpoint(out / keys.CHECKPOINT_FILE, {k: v for k, v in payload.items() if k != "format"})
    return out


@pytest.mark.parametrize(
    "spoil, message",
    [
        (lambda p: p.pop("config"), "holds no training config"),
        (lambda p: p.update(model="weights"), "holds no model weights"),
    ],
)
def test_a_payload_without_its_parts_is_refused_as_load_checkpoint_refuses_it(
    run: Path, tmp_path: Path, spoil, message: str
) -> None:
    bad = _rewritten(run, tmp_path, spoil)
    for reader in (read_checkpoint_info, load_checkpoint):
        with pytest.raises(PantryError, match=message):
            reader(bad)


def test_foreign_files_are_one_line_errors(tmp_path: Path) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"junk")
    # a torch-style archive whose pickle calls a function no checkpoint holds
    evil = tmp_path / "evil.pt"
    with zipfile.ZipFile(evil, "w") as archive:
        archive.writestr("archive/data.pkl", pickle.dumps({"format": "pantry-checkpoint-1", "x": os.getcwd}))
    other = tmp_path / "other.pt"
    buffer = io.BytesIO()
    torch.save({"weights": torch.zeros(2)}, buffer)
    other.write_bytes(buffer.getvalue())
    for path, message in [
        (junk, "is not a pantry checkpoint"),
        (evil, "is not allowed"),
        (other, "format 'pantry-checkpoint-1' expected"),
        (tmp_path / "none.pt", "does not exist"),
    ]:
        with pytest.raises(PantryError, match=message) as err:
            read_checkpoint_info(path)
        assert "\n" not in str(err.value)


def test_the_report_imports_no_torch() -> None:
    script = "import sys, pantry.report.write; print('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False"]
