"""`pantry train`: learning beats the baseline, runs are reproducible and resumable, files read back."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import torch
from rerun.chunk import RrdReader

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.config import ModelConfig
from pantry.dataset import write_dataset
from pantry.dataset.tensors import load_dataset
from pantry.errors import PantryError
from pantry.outputs import staging_path
from pantry.train import loop
from pantry.train.checkpoint import load_checkpoint, model_from_checkpoint
from pantry.train.loop import train
from pantry.train.split import split_indices
from pantry.train.state import resumable
from tests.conftest import generate_config

CONF = Path(__file__).resolve().parents[2] / "conf"


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "n5"
    write_dataset(out, generate_config("n_graphs=400", "seed=5"))
    return out


def train_config(data: Path, out: Path, *overrides: str):
    return to_schema(compose_config("train", [f"data={data}", f"out={out}", "progress=false", *overrides]))


@pytest.mark.parametrize("name", sorted(p.stem for p in (CONF / "model").glob("*.yaml")))
def test_every_model_config_composes_and_runs(name: str, data: Path, tmp_path) -> None:
    cfg = train_config(data, tmp_path, f"model={name}")
    from pantry.train.checkpoint import model_from_config

    model = model_from_config(cfg.model)
    batch = load_dataset(data).subset(torch.arange(4))
    logits = model(
        batch.features(cfg.model.include_sizes, cfg.model.include_world), batch.batch, batch.n_graphs
    )
    assert logits.shape == (20, keys.N_CLASSES)


def _fresh_accuracy(run: Path, fresh: Path) -> float:
    """Accuracy of the run's checkpoint on every state of another dataset (new episodes)."""
    from pantry.train.metrics import predict

    net = model_from_checkpoint(load_checkpoint(run))
    part = load_dataset(fresh)
    logits = predict(net, part.features(), part.batch, part.n_graphs)
    return float((logits.argmax(1) == part.y).double().mean())


def test_gnn_learns_more_than_the_baseline(data: Path, tmp_path) -> None:
    gnn = train(train_config(data, tmp_path / "gnn", "model=gnn", "epochs=40"))
    base = train(train_config(data, tmp_path / "base", "model=baseline", "epochs=40"))
    # scored on 300 fresh states: the episode split's own test split is only ~80 states
    write_dataset(tmp_path / "fresh", generate_config("n_graphs=300", "seed=6"))
    fresh = {name: _fresh_accuracy(tmp_path / name, tmp_path / "fresh") for name in ("gnn", "base")}
    assert fresh["gnn"] > fresh["base"] + 0.03, fresh
    assert gnn["train_accuracy"] > base["train_accuracy"] + 0.05
    # the baseline can only learn the label frequencies: about the share of `leave`
    labels = load_dataset(data).y
    assert abs(base["train_accuracy"] - float((labels == keys.LEAVE).float().mean())) < 0.08


def test_outputs_and_same_seed_same_metrics(data: Path, tmp_path) -> None:
    a = train(train_config(data, tmp_path / "a", "epochs=3", "seed=4"))
    b = train(train_config(data, tmp_path / "b", "epochs=3", "seed=4"))
    assert a == b
    assert (tmp_path / "a" / keys.METRICS_PARQUET).read_bytes() == (
        tmp_path / "b" / keys.METRICS_PARQUET
    ).read_bytes()
    table = pq.read_table(tmp_path / "a" / keys.METRICS_PARQUET)
    # test every epoch; train and val at epoch 0 and the last (score_every=10)
    assert table.column("split").to_pylist() == [
        "train",
        "test",
        "val",
        "test",
        "test",
        "train",
        "test",
        "val",
    ]
    assert table.column("epoch").to_pylist() == [0, 0, 0, 1, 2, 3, 3, 3]
    assert {
        "epoch",
        "split",
        "loss",
        "accuracy",
        "recall_target",
        "recall_leave",
        "recall_intermediate",
    } <= set(table.column_names)
    ckpt = torch.load(tmp_path / "a" / keys.CHECKPOINT_FILE, weights_only=True)
    assert ckpt["config"]["seed"] == 4 and len(ckpt["fingerprints"][0]) == 64
    assert "seed: 4" in (tmp_path / "a" / keys.CONFIG_YAML).read_text()
    assert json.loads((tmp_path / "a" / keys.METRICS_JSON).read_text())["test_accuracy"] == a["test_accuracy"]
    again = train(train_config(data, tmp_path / "a", "epochs=3", "seed=4"))
    assert again.get("up_to_date")


def test_resume_after_interruption_matches_uninterrupted(data: Path, tmp_path, monkeypatch) -> None:
    whole = train(train_config(data, tmp_path / "whole", "epochs=5"))
    saves = {"n": 0}
    real_save = loop.save_checkpoint

    def save_then_die(path, payload):
        real_save(path, payload)
        saves["n"] += 1
        if saves["n"] == 2:
            raise KeyboardInterrupt  # as if the run were killed after epoch 2

    monkeypatch.setattr(loop, "save_checkpoint", save_then_die)
    with pytest.raises(KeyboardInterrupt):
        train(train_config(data, tmp_path / "cut", "epochs=5", "checkpoint_every=2"))
    monkeypatch.setattr(loop, "save_checkpoint", real_save)
    assert not (tmp_path / "cut").exists()  # a killed run never reads as finished ...
    assert load_checkpoint(staging_path(tmp_path / "cut"))["epoch"] == 4  # ... yet it kept checkpoints 2, 4
    with pytest.raises(PantryError, match="resume=true"):
        train(train_config(data, tmp_path / "cut", "epochs=5"))
    # what a job run again after its node died does (pantry.reproduce.on_ray): resume it
    cut = resumable(train_config(data, tmp_path / "cut", "epochs=5"))
    assert cut.resume and not resumable(train_config(data, tmp_path / "whole", "epochs=5")).resume
    resumed = train(cut)
    assert resumed == whole
    whole_rows = pq.read_table(tmp_path / "whole" / keys.METRICS_PARQUET).to_pylist()
    assert pq.read_table(tmp_path / "cut" / keys.METRICS_PARQUET).to_pylist() == whole_rows


def test_bad_checkpoints_are_refused(data: Path, tmp_path) -> None:
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"definitely not a checkpoint")
    with pytest.raises(PantryError, match="not a pantry checkpoint") as err:
        load_checkpoint(junk)
    assert "\n" not in str(err.value)
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    with pytest.raises(PantryError, match="not a pantry checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    train(train_config(data, tmp_path / "gnn", "epochs=1"))
    payload = load_checkpoint(tmp_path / "gnn")
    model_from_checkpoint(payload, expected=ModelConfig(name="gnn"))
    with pytest.raises(PantryError, match="holds model gnn"):
        model_from_checkpoint(payload, expected=ModelConfig(name="mlp"))
    with pytest.raises(PantryError, match="another config"):
        train(train_config(data, tmp_path / "gnn", "epochs=1", "model=mlp", "resume=true"))


def test_mlp_refuses_other_object_counts(tmp_path) -> None:
    write_dataset(tmp_path / "n7", generate_config("n_graphs=20", "n_objects=7"))
    with pytest.raises(PantryError, match="exactly 5 objects"):
        train(train_config(tmp_path / "n7", tmp_path / "run", "model=mlp", "epochs=1"))


def test_geometric_refuses_a_clearance_other_than_its_datas_world(tmp_path) -> None:
    # conf/world/sim.yaml's gripper_clearance is 0.05 m, conf/model/geometric.yaml's 0.03 m
    write_dataset(tmp_path / "sim", generate_config("world=sim", "n_graphs=10", "n_objects=3"))
    with pytest.raises(
        PantryError,
        match=r"model=geometric is built for gripper_clearance=0.03 \(model.clearance\), but .*world.gripper_clearance=0.05",
    ):
        train(train_config(tmp_path / "sim", tmp_path / "run", "model=geometric", "epochs=1"))
    cfg = train_config(
        tmp_path / "sim", tmp_path / "run", "model=geometric", "model.clearance=0.05", "epochs=1"
    )
    train(cfg)  # the clearance of its data: trains
    from pantry.rollout.runner import resolve_config

    def rollout(*overrides: str):
        return to_schema(compose_config("rollout", [f"run={tmp_path / 'run'}", *overrides]))

    # rolled out on the world it learnt from it runs; on the paper's table (0.03 m) it is refused
    assert resolve_config(rollout())[0].world.gripper_clearance == 0.05
    with pytest.raises(
        PantryError,
        match=r"clearance=0.05 \(model.clearance\), but the rollout's world has world.gripper_clearance=0.03",
    ):
        resolve_config(rollout("world=table", "world_from_run=false"))


def test_mixed_datasets_concatenate(data: Path, tmp_path) -> None:
    write_dataset(tmp_path / "n3", generate_config("n_graphs=50", "n_objects=3"))
    final = train(train_config(f"[{data},{tmp_path / 'n3'}]", tmp_path / "run", "epochs=1"))
    assert sum(final["split_sizes"].values()) == 450 and len(final["fingerprints"]) == 2


def test_episode_split_keeps_episodes_apart(data: Path) -> None:
    dataset = load_dataset(data)
    splits = split_indices(dataset, "episode", 0.7, 0.2, seed=0)
    episodes = {name: set(dataset.episode[idx].tolist()) for name, idx in splits.items()}
    assert not episodes["train"] & episodes["test"] and not episodes["train"] & episodes["val"]
    assert not episodes["test"] & episodes["val"]
    assert sum(len(i) for i in splits.values()) == dataset.n_graphs
    assert abs(len(splits["train"]) / dataset.n_graphs - 0.7) < 0.05
    graph = split_indices(dataset, "graph", 0.7, 0.2, seed=0)
    assert [len(graph[s]) for s in ("train", "test", "val")] == [280, 80, 40]


def test_rerun_save_writes_one_row_per_epoch_per_metric(data: Path, tmp_path) -> None:
    train(train_config(data, tmp_path, "epochs=3", "rerun=save", "score_every=1"))
    rows: dict[str, int] = {}
    for chunk in RrdReader(tmp_path / keys.TRAIN_RRD).stream():
        if chunk.entity_path.startswith("/metrics/") and not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    expected = {f"/metrics/{s}/{m}" for s in ("train", "test", "val") for m in loop.METRIC_NAMES}
    # a recall with no examples of its class is skipped, never logged as NaN
    assert {"/metrics/train/loss", "/metrics/test/accuracy"} <= set(rows) <= expected
    assert all(count == 4 for count in rows.values())  # epochs 0..3


def test_checkpoint_does_not_grow_with_the_epochs(data: Path, tmp_path) -> None:
    short = train_config(data, tmp_path / "short", "epochs=2")
    long = train_config(data, tmp_path / "long", "epochs=30")
    train(short)
    train(long)
    sizes = [(Path(c.out) / keys.CHECKPOINT_FILE).stat().st_size for c in (short, long)]
    assert abs(sizes[0] - sizes[1]) < 64  # epoch and config numbers differ, the history is not there
    assert "metrics" not in load_checkpoint(long.out)
    rows = pq.read_table(Path(long.out) / keys.METRICS_PARQUET).to_pylist()
    assert [r["epoch"] for r in rows if r["split"] == "train"] == [0, 10, 20, 30]
    assert [r["epoch"] for r in rows if r["split"] == "test"] == list(range(31))


def test_resume_trims_metrics_written_after_the_last_checkpoint(data: Path, tmp_path, monkeypatch) -> None:
    whole = train(train_config(data, tmp_path / "whole", "epochs=4"))
    real_save = loop.save_checkpoint

    def die_at_epoch_4(path, payload):
        if payload["epoch"] == 4:  # metrics.parquet of epoch 4 is written, its checkpoint is not
            raise KeyboardInterrupt
        real_save(path, payload)

    monkeypatch.setattr(loop, "save_checkpoint", die_at_epoch_4)
    with pytest.raises(KeyboardInterrupt):
        train(train_config(data, tmp_path / "cut", "epochs=4", "checkpoint_every=2"))
    monkeypatch.setattr(loop, "save_checkpoint", real_save)
    assert (
        max(pq.read_table(staging_path(tmp_path / "cut") / keys.METRICS_PARQUET).column("epoch").to_pylist())
        == 4
    )
    resumed = train(train_config(data, tmp_path / "cut", "epochs=4", "checkpoint_every=2", "resume=true"))
    assert resumed == whole


def test_dense_batches_match_subset(data: Path) -> None:
    from pantry.train.batches import Batches

    dataset = load_dataset(data)
    other = dataset.subset(torch.arange(dataset.n_graphs).flip(0))
    batches = Batches.of([dataset, other], include_sizes=True)
    assert batches.x is not None
    graphs = torch.tensor([[7, 3, 11, 0], [1, 2, 3, 4]])
    x, batch, n_graphs, y = batches.take(graphs)
    for k, part in enumerate([dataset, other]):
        sub = part.subset(graphs[k])
        assert n_graphs == 4 and torch.equal(batch, sub.batch) and torch.equal(y[k], sub.y)
        assert torch.equal(x[k], torch.cat([sub.pos, sub.goal, sub.sizes], dim=1))


def test_each_split_is_scored_on_its_own_graphs(data: Path, tmp_path) -> None:
    """metrics.json's accuracies equal a plain count of right answers on each split's graphs."""
    cfg = train_config(data, tmp_path, "epochs=2")
    final = train(cfg)
    model = model_from_checkpoint(load_checkpoint(tmp_path / keys.CHECKPOINT_FILE)).eval()
    dataset = load_dataset(data)
    splits = split_indices(dataset, cfg.split, cfg.train_fraction, cfg.test_fraction, cfg.seed)
    for name, idx in splits.items():
        part = dataset.subset(idx)
        with torch.no_grad():
            pred = model(part.features(), part.batch, part.n_graphs).argmax(dim=1).tolist()
        right = sum(p == y for p, y in zip(pred, part.y.tolist()))
        assert final[f"{name}_accuracy"] == pytest.approx(right / len(pred), abs=1e-12), name
