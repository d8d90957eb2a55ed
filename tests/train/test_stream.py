"""Training from record batches (stream=true) gives the bytes of training from whole tables."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import stream as stream_module
from pantry.dataset import write_dataset
from pantry.dataset.stream import stream_dataset
from pantry.dataset.tensors import load_dataset
from pantry.errors import PantryError
from pantry.train import loop
from pantry.train.checkpoint import load_checkpoint
from tests.conftest import generate_config


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("stream")
    # two datasets of other object counts: the batches cut graphs, the run concatenates them
    sets = [root / "n4", root / "n3"]
    write_dataset(sets[0], generate_config("n_graphs=60", "n_objects=4", "seed=2"))
    write_dataset(sets[1], generate_config("n_graphs=40", "n_objects=3", "seed=5"))
    return sets


def test_a_streamed_dataset_holds_the_tensors_of_a_whole_read(data: list[Path]) -> None:
    whole, streamed = load_dataset(data[0]), stream_dataset(data[0], batch_rows=7)
    for name in ("pos", "goal", "sizes", "y", "batch", "n_objects", "episode", "world"):
        a, b = getattr(whole, name), getattr(streamed, name)
        assert a.dtype == b.dtype and torch.equal(a, b), name
    assert whole.fingerprints == streamed.fingerprints


def config(data: list[Path], out: Path, stream: str):
    args = [f"data=[{','.join(map(str, data))}]", f"out={out}", "epochs=3", "progress=false"]
    return to_schema(compose_config("train", [*args, "seed=4", "checkpoint_every=2", f"stream={stream}"]))


def test_streamed_training_writes_the_bytes_of_in_memory_training(data, tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(stream_module, "BATCH_ROWS", 11)  # many batches, cutting graphs
    reads: list[str] = []
    for name in ("stream_datasets", "load_datasets"):
        real = getattr(loop, name)
        monkeypatch.setattr(loop, name, lambda paths, real=real, name=name: reads.append(name) or real(paths))
    whole, streamed = config(data, tmp_path / "whole", "false"), config(data, tmp_path / "streamed", "true")
    [a] = loop.train_many([whole])
    [b] = loop.train_many([streamed])
    assert reads == ["load_datasets", "stream_datasets"]
    assert a == b
    wa, wb = Path(whole.out), Path(streamed.out)
    for name in (keys.METRICS_PARQUET, keys.METRICS_JSON, keys.SPLIT_FILE, keys.EPOCH_CURVE_CSV):
        assert (wa / name).read_bytes() == (wb / name).read_bytes(), name
    ca, cb = load_checkpoint(wa), load_checkpoint(wb)
    for part in ("model", "optimiser"):
        flat_a, flat_b = _tensors(ca[part]), _tensors(cb[part])
        assert flat_a.keys() == flat_b.keys() and all(torch.equal(flat_a[k], flat_b[k]) for k in flat_a)
    assert torch.equal(ca["batch_order"], cb["batch_order"])
    assert ca["fingerprints"] == cb["fingerprints"] and ca["split_sizes"] == cb["split_sizes"]
    assert ca["config"] | {"out": "", "stream": ""} == cb["config"] | {"out": "", "stream": ""}


def _tensors(tree, prefix: str = "") -> dict[str, torch.Tensor]:
    if isinstance(tree, torch.Tensor):
        return {prefix: tree}
    if isinstance(tree, dict):
        return {k: v for key, sub in tree.items() for k, v in _tensors(sub, f"{prefix}.{key}").items()}
    if isinstance(tree, list | tuple):
        return {k: v for i, sub in enumerate(tree) for k, v in _tensors(sub, f"{prefix}.{i}").items()}
    return {prefix: torch.tensor(float(tree))} if isinstance(tree, int | float) else {}


def test_stream_auto_streams_only_above_the_size(data, tmp_path, monkeypatch) -> None:
    auto = config(data, tmp_path / "auto", "auto")
    monkeypatch.setattr(loop, "STREAM_ABOVE_BYTES", 0)
    assert loop.streams(auto)
    monkeypatch.setattr(loop, "STREAM_ABOVE_BYTES", 1 << 40)
    assert not loop.streams(auto)
    assert loop.streams(config(data, tmp_path / "on", "true"))


def test_a_bad_stream_value_is_refused(data, tmp_path) -> None:
    with pytest.raises(
        (PantryError, ValueError), match="stream must be auto, true or false, got 'sometimes'"
    ):
        config(data, tmp_path / "x", "sometimes")
