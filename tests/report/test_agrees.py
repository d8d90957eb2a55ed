"""The report's `agrees` column says yes exactly when our figure meets the paper's claim.

Hand-derived: the paper claims gnn > 95 %, mlp about 80 %, baseline about 62 %
(within 5 points), and gnn zero-shot > 85 % for 6 to 15 objects.
"""

from __future__ import annotations

from pantry.report import markdown
from pantry.report.paper import Claim


def run_rows(model: str, accuracies: list[float]) -> list[dict]:
    return [
        {
            "run": f"{model}_s{seed}",
            "model": model,
            "seed": seed,
            "epochs": 10,
            "test_accuracy": acc,
            "source": "train",
            "train_n_objects": 5,
            "n_objects": 5,
            "accuracy": acc,
        }
        for seed, acc in enumerate(accuracies)
    ]


def test_claims_by_hand() -> None:
    assert Claim(">", 0.95).agrees(0.96) and not Claim(">", 0.95).agrees(0.95)
    assert Claim("≈", 0.80).agrees(0.84) and Claim("≈", 0.80).agrees(0.76)
    assert not Claim("≈", 0.80).agrees(0.86) and not Claim("≈", 0.80).agrees(0.70)


def test_final_accuracy_agrees_column() -> None:
    results = (
        run_rows("gnn", [0.97, 0.99])  # mean 0.98 > 0.95: yes
        + run_rows("mlp", [0.50, 0.60])  # mean 0.55, far from 0.80: no
        + run_rows("baseline", [0.61, 0.65])  # mean 0.63, within 5 points of 0.62: yes
    )
    rows = {row[0]: row for row in markdown.final_accuracy_rows(results)}
    agrees = {label: row[-1] for label, row in rows.items()}
    assert sorted(agrees.values()) == ["no", "yes", "yes"]
    by_mean = {row[6]: row[-1] for row in rows.values()}  # label, runs, seeds, epochs, split, min, mean
    assert by_mean == {"98.0 %": "yes", "55.0 %": "no", "63.0 %": "yes"}
    # min / mean / max over seeds, by hand
    assert sorted(tuple(row[5:8]) for row in rows.values()) == [
        ("50.0 %", "55.0 %", "60.0 %"),
        ("61.0 %", "63.0 %", "65.0 %"),
        ("97.0 %", "98.0 %", "99.0 %"),
    ]


def test_final_accuracy_below_the_bound_disagrees() -> None:
    (row,) = markdown.final_accuracy_rows(run_rows("gnn", [0.90, 0.92]))
    assert row[-1] == "no"


def test_zero_shot_agrees_column() -> None:
    def row(n: int, acc: float) -> dict:
        return {
            "run": "gnn_s0",
            "model": "gnn",
            "source": "eval",
            "applicable": True,
            "n_objects": n,
            "accuracy": acc,
            "n_graphs": 100,
        }

    rows = markdown.zero_shot_rows([row(5, 0.97), row(8, 0.90), row(12, 0.70)], "gnn")
    agrees = {r[0]: r[-1] for r in rows}
    assert agrees == {5: "", 8: "yes", 12: "no"}  # no claim at 5 in the zero-shot range
