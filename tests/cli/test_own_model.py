"""A user's own PyTorch Geometric network (GATv2Conv layers, examples/my_models.py, outside the
package) through the whole pipeline as a user types it: train, evaluate, rollout, report."""

from __future__ import annotations

import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from pantry.cli.main import main

pytest.importorskip("torch_geometric.nn")
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def pantry(capsys, *argv: str) -> str:
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_gatv2_model_trains_evaluates_rolls_out_and_is_reported(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLES))  # PYTHONPATH=examples
    monkeypatch.chdir(tmp_path)
    quiet = "progress=false"
    pantry(capsys, "generate", "n_objects=3", "n_graphs=60", "seed=0", "out=data/n3", quiet)
    run = "sweep/gat_s0"
    out = pantry(
        capsys, "train", "model._target_=my_models.GATv2Planner", "+model.args.hidden=8",
        "data=data/n3", "epochs=3", f"out={run}", quiet,
    )  # fmt: skip
    assert out.startswith(f"wrote {run}: gatv2planner after 3 epochs")
    out = pantry(capsys, "evaluate", f"run={run}", "n_objects=[2,4]", "n_graphs=20", f"out={run}/eval", quiet)
    assert out.startswith(f"wrote {run}/eval: accuracy n=2: ")
    out = pantry(
        capsys, "rollout", f"run={run}", "policy=masked", "n_objects=3", "episodes=3",
        f"out={run}/rollout", quiet,
    )  # fmt: skip
    assert out.startswith(f"wrote {run}/rollout: policy masked, 3 episodes of 3 objects")
    out = pantry(capsys, "report", "sweep=sweep", "out=sweep/report")
    assert "1 runs gathered" in out
    report = (tmp_path / "sweep/report/REPORT.md").read_text()
    rows = [line for line in report.splitlines() if line.startswith("| gatv2planner |")]
    assert any("| masked |" in row for row in rows), report  # the rollout table
    assert len(rows) >= 3  # the accuracy, per-class and rollout tables at least
    results = pq.read_table(tmp_path / "sweep/report/results.parquet").to_pylist()
    assert {r["model"] for r in results} == {"gatv2planner"}
    assert {r["n_objects"] for r in results} >= {2, 4}
    sys.modules.pop("my_models", None)
