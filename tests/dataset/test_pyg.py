"""to_pyg against PyTorch Geometric itself, and a run's split.parquet scored by evaluate.

The reference network is built from PyG's own GraphConv and Linear layers and
loaded with a pantry checkpoint; it must give pantry's predictions.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import torch
from torch import nn

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import to_pyg, write_dataset
from pantry.dataset.tensors import load_dataset
from pantry.evaluate.zero_shot import evaluate_run
from pantry.train.loop import train
from pantry.train.metrics import predict
from tests.conftest import generate_config

pyg_nn = pytest.importorskip("torch_geometric.nn")
pyg_loader = pytest.importorskip("torch_geometric.loader")


class PygGNN(nn.Module):
    """The paper's network written with PyG's layers (the state-dict names match pantry's)."""

    def __init__(self, hidden: int = 50) -> None:
        super().__init__()
        self.convs = nn.ModuleList([pyg_nn.GraphConv(6, hidden), pyg_nn.GraphConv(hidden, hidden)])
        self.head = nn.Linear(hidden, 3)

    def forward(self, x, edge_index):
        for conv in self.convs:
            x = conv(x, edge_index).relu()
        return self.head(x)


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("pyg")
    data = root / "n4"
    write_dataset(data, generate_config("n_graphs=60", "seed=8", "n_objects=4"))
    out = root / "gnn"
    cfg = compose_config(
        "train", [f"data={data}", f"out={out}", "progress=false", "epochs=3", "split=episode"]
    )
    train(to_schema(cfg))
    return data, out


def test_data_objects_hold_the_complete_graph_and_raw_columns(run) -> None:
    data, _ = run
    graphs = to_pyg(data)
    nodes = pq.read_table(data / keys.NODES_FILE).to_pylist()
    assert len(graphs) == 60
    g = graphs[7]
    rows = [r for r in nodes if r[keys.GRAPH_ID] == 7]
    assert g.num_nodes == 4 and g.graph_id == 7
    pairs = {(int(s), int(t)) for s, t in g.edge_index.t().tolist()}
    assert pairs == {(i, j) for i in range(4) for j in range(4) if i != j}  # complete, no self loops
    expected_x = [[r[c] for c in (*keys.POS, *keys.GOAL)] for r in rows]
    torch.testing.assert_close(g.x, torch.tensor(expected_x, dtype=torch.float32))
    assert g.y.tolist() == [r[keys.LABEL] for r in rows]
    assert g.object_type == [r[keys.OBJECT_TYPE] for r in rows]
    assert g.sizes.dtype == torch.float64 and g.sizes[2, 1].item() == rows[2][keys.SIZE[1]]
    graph_row = pq.read_table(data / keys.GRAPHS_FILE).to_pylist()[7]
    assert (g.action_node, g.action_kind) == (graph_row[keys.ACTION_NODE], graph_row[keys.ACTION_KIND])


def test_pyg_graphconv_with_a_pantry_checkpoint_gives_pantrys_predictions(run) -> None:
    data, out = run
    payload = torch.load(out / keys.CHECKPOINT_FILE, weights_only=True)
    reference = PygGNN()
    reference.load_state_dict(payload["model"], strict=True)
    batch = next(iter(pyg_loader.DataLoader(to_pyg(data), batch_size=60)))
    with torch.no_grad():
        theirs = reference(batch.x, batch.edge_index)  # (240, 3)
    from pantry.train.checkpoint import model_from_checkpoint

    ours_data = load_dataset(data)
    ours = predict(model_from_checkpoint(payload), ours_data.features(), ours_data.batch, ours_data.n_graphs)
    torch.testing.assert_close(ours, theirs, rtol=2e-5, atol=2e-5)
    assert torch.equal(ours.argmax(1), theirs.argmax(1))


def test_split_file_covers_every_state_once_and_evaluate_scores_it(run, tmp_path) -> None:
    data, out = run
    split = pq.read_table(out / keys.SPLIT_FILE).to_pylist()
    assert sorted(r[keys.GRAPH_ID] for r in split) == list(range(60))
    assert {r[keys.SPLIT_DATASET] for r in split} == {str(data)}
    sizes = json.loads((out / keys.PROVENANCE_FILE).read_text())["inputs"][
        "split_sizes"
    ]  # identity, not metrics
    for name in keys.SPLIT_NAMES:
        assert sum(r[keys.SPLIT] == name for r in split) == sizes[name]
    # split=episode: no episode on two sides (checked through the dataset, not the split code)
    episode = {
        r[keys.GRAPH_ID]: r[keys.EPISODE_ID] for r in pq.read_table(data / keys.GRAPHS_FILE).to_pylist()
    }
    sides: dict[int, set] = {}
    for r in split:
        sides.setdefault(episode[r[keys.GRAPH_ID]], set()).add(r[keys.SPLIT])
    assert all(len(s) == 1 for s in sides.values())

    # evaluate split=test: the accuracy PyG's network gets on exactly those states
    cfg = compose_config(
        "evaluate", [f"run={out}", "split=test", f"out={tmp_path / 'eval'}", "progress=false"]
    )
    (row,) = evaluate_run(to_schema(cfg))
    test_ids = {r[keys.GRAPH_ID] for r in split if r[keys.SPLIT] == "test"}
    reference = PygGNN()
    reference.load_state_dict(torch.load(out / keys.CHECKPOINT_FILE, weights_only=True)["model"])
    graphs = [g for g in to_pyg(data) if g.graph_id in test_ids]
    batch = next(iter(pyg_loader.DataLoader(graphs, batch_size=len(graphs))))
    with torch.no_grad():
        correct = int((reference(batch.x, batch.edge_index).argmax(1) == batch.y).sum()) / len(batch.y)
    assert row["n_graphs"] == len(test_ids) and row["accuracy"] == pytest.approx(correct, abs=1e-9)
    summary = json.loads((tmp_path / "eval" / keys.PROVENANCE_FILE).read_text())["inputs"]  # what was scored
    assert summary["split"] == "test" and summary["split_run"] == str(out)
