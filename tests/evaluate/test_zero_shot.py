"""`pantry evaluate`: per-count accuracy on fresh datasets, MLP not applicable elsewhere, caching."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.dataset import read_info, write_dataset
from pantry.errors import PantryError
from pantry.evaluate.zero_shot import CONFUSION_COLUMNS, evaluate_run
from pantry.train.loop import train
from tests.conftest import generate_config


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("eval")
    write_dataset(root / "n5", generate_config("n_graphs=150", "seed=2"))
    for model in ("gnn", "mlp"):
        cfg = compose_config(
            "train",
            [f"model={model}", f"data={root / 'n5'}", f"out={root / model}", "epochs=2", "progress=false"],
        )
        train(to_schema(cfg))
    return root


def evaluate(root: Path, run: str, *overrides: str):
    cfg = compose_config(
        "evaluate",
        [f"run={root / run}", f"data_root={root / 'eval'}", "n_graphs=30", "progress=false", *overrides],
    )
    return evaluate_run(to_schema(cfg))


def test_rows_per_object_count_with_confusion_counts(runs: Path) -> None:
    rows = evaluate(runs, "gnn", "n_objects=[1,3,7]")
    assert [r["n_objects"] for r in rows] == [1, 3, 7]
    for r in rows:
        assert r["applicable"] and r["n_graphs"] == 30
        counts = [r[c] for c in CONFUSION_COLUMNS]
        assert sum(counts) == 30 * r["n_objects"]
        correct = r["n_target_as_target"] + r["n_leave_as_leave"] + r["n_intermediate_as_intermediate"]
        assert r["accuracy"] == pytest.approx(correct / sum(counts))
    table = pq.read_table(runs / "gnn" / "eval" / keys.EVALUATION_FILE)
    assert table.num_rows == 3
    summary = json.loads((runs / "gnn" / "eval" / keys.METRICS_JSON).read_text())
    assert summary["accuracy_by_n_objects"]["3"] == rows[1]["accuracy"]
    # fresh datasets: the evaluation seed, the training data's generator
    info = read_info(rows[1]["dataset"])
    assert info["seed"] == 1000 and info["config"]["world"] == read_info(runs / "n5")["config"]["world"]


def test_mlp_is_not_applicable_at_other_counts(runs: Path) -> None:
    rows = evaluate(runs, "mlp", "n_objects=[3,5]")
    assert [(r["n_objects"], r["applicable"]) for r in rows] == [(3, False), (5, True)]
    assert rows[0]["accuracy"] is None and rows[1]["accuracy"] > 0
    summary = json.loads((runs / "mlp" / "eval" / keys.METRICS_JSON).read_text())
    assert list(summary["accuracy_by_n_objects"]) == ["5"]
    assert summary["mean_accuracy"] == rows[1]["accuracy"]  # numbers only: identity is elsewhere
    made = json.loads((runs / "mlp" / "eval" / keys.PROVENANCE_FILE).read_text())
    assert made["inputs"]["not_applicable"] == [3] and made["inputs"]["model"] == "mlp"
    # the plot table holds the applicable counts only, with the rows' accuracy
    csv = (runs / "mlp" / "eval" / keys.OBJECT_COUNT_CSV).read_text().splitlines()
    assert csv[0] == "n_objects,accuracy" and len(csv) == 2
    assert csv[1].split(",")[0] == "5" and float(csv[1].split(",")[1]) == rows[1]["accuracy"]


def test_same_checkpoint_and_data_reuse_the_evaluation(runs: Path) -> None:
    out = f"out={runs / 'gnn' / 'eval_reuse'}"
    evaluate(runs, "gnn", "n_objects=[2]", out)
    path = runs / "gnn" / "eval_reuse" / keys.EVALUATION_FILE
    stamp = path.stat().st_mtime_ns
    evaluate(runs, "gnn", "n_objects=[2]", out)
    assert path.stat().st_mtime_ns == stamp
    # another config over it: refused, and the earlier evaluation is kept, unless overwrite=true
    with pytest.raises(PantryError, match="overwrite=true"):
        evaluate(runs, "gnn", "n_objects=[3]", out)
    assert path.stat().st_mtime_ns == stamp
    rows = evaluate(runs, "gnn", "n_objects=[3]", out, "overwrite=true")
    assert [r["n_objects"] for r in rows] == [3] and pq.read_table(path).num_rows == 1


def test_explicit_data_folders_expand(runs: Path) -> None:
    evaluate(runs, "gnn", "n_objects=[2,4]", f"out={runs / 'gnn' / 'eval_24'}")
    rows = evaluate(runs, "gnn", f"data=[{runs / 'eval'}]", f"out={runs / 'gnn' / 'eval_all'}")
    assert {r["n_objects"] for r in rows} >= {2, 4}


def test_evaluation_seed_must_differ_from_training_seed(runs: Path) -> None:
    with pytest.raises(PantryError, match="also a training dataset seed"):
        evaluate(runs, "gnn", "seed=2", f"out={runs / 'gnn' / 'eval_leak'}")


def test_scoring_in_chunks_equals_one_pass(monkeypatch) -> None:
    """Large scenes are scored a few graphs per pass; the logits are those of one pass."""
    import torch

    from pantry.dataset.tensors import GraphDataset
    from pantry.evaluate import zero_shot
    from pantry.model import Relational

    sizes = torch.tensor([3, 5, 1, 4, 4, 2])
    n_nodes = int(sizes.sum())
    x = torch.rand(n_nodes, 6, generator=torch.Generator().manual_seed(0))
    zeros = torch.zeros(n_nodes, 3)
    batch = torch.repeat_interleave(torch.arange(len(sizes)), sizes)
    data = GraphDataset(
        x[:, :3], x[:, 3:], zeros, torch.zeros(n_nodes, dtype=torch.int64), batch, sizes, torch.arange(6)
    )
    torch.manual_seed(0)
    net = Relational(hidden=8).eval()
    whole = zero_shot.predict_in_chunks(net, data, False)
    monkeypatch.setattr(zero_shot, "PAIRS_PER_PASS", 30)  # one or two graphs per pass
    torch.testing.assert_close(zero_shot.predict_in_chunks(net, data, False), whole, rtol=1e-6, atol=1e-6)
    with torch.no_grad():
        torch.testing.assert_close(whole, net(x, batch, len(sizes)), rtol=1e-6, atol=1e-6)
