"""The report's tables: results per run and object count, test curves, rollout success.

Every figure and every number in REPORT.md is drawn from these rows, so the
Parquet files written beside REPORT.md are enough to check it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import pyarrow as pa

from pantry import keys
from pantry.paths import resolve_recorded
from pantry.report.collect import Output, Run, Sweep
from pantry.rollout.outputs import headline_rates

MODEL_LABELS = {"gnn": "GNN", "mlp": "NN (MLP)", "baseline": "baseline"}
RECALL_COLUMNS = [f"recall_{name}" for name in keys.LABEL_NAMES]
CONFUSION_COLUMNS = [f"n_{t}_as_{p}" for t in keys.LABEL_NAMES for p in keys.LABEL_NAMES]

RESULTS_SCHEMA = pa.schema(
    [
        ("run", pa.string()),  # the run folder relative to the sweep
        ("model", pa.string()),
        ("seed", pa.int64()),
        ("split", pa.string()),  # how train/test/val were drawn: graph | episode
        ("epochs", pa.int64()),
        ("lr", pa.float64()),
        ("batch_size", pa.int64()),
        ("hidden", pa.int64()),
        ("layers", pa.int64()),
        ("train_n_objects", pa.int64()),  # null when the training data mixes counts or is gone
        ("n_objects", pa.int64()),
        ("source", pa.string()),  # eval: a zero-shot evaluation; test: the run's own test split
        ("applicable", pa.bool_()),  # false: the model cannot take scenes of this size (the mlp)
        ("n_graphs", pa.int64()),
        ("accuracy", pa.float64()),
        ("loss", pa.float64()),
        *[(name, pa.float64()) for name in RECALL_COLUMNS],
        ("train_accuracy", pa.float64()),
        ("test_accuracy", pa.float64()),
        ("val_accuracy", pa.float64()),
        *[(name, pa.int64()) for name in CONFUSION_COLUMNS],  # null for source=test
        ("dataset", pa.string()),  # the evaluation dataset (null for source=test)
        ("evaluation", pa.string()),  # the evaluation folder relative to the sweep
    ]
)

ROLLOUTS_SCHEMA = pa.schema(
    [
        ("rollout", pa.string()),  # the rollout folder relative to the sweep
        ("run", pa.string()),  # null for a policy that needs no run (expert, random)
        ("model", pa.string()),
        ("seed", pa.int64()),
        ("policy", pa.string()),
        ("n_objects", pa.int64()),
        ("episodes", pa.int64()),
        ("success_rate", pa.float64()),
        ("mean_steps_ratio", pa.float64()),  # steps / expert steps, over solved episodes
        ("illegal_move_rate", pa.float64()),  # illegal moves per step taken
    ]
)


def model_label(name: str) -> str:
    base, _, variant = name.partition(" ")
    label = MODEL_LABELS.get(base, base)
    return f"{label} ({variant})" if variant else label


def plural(count: int, noun: str) -> str:
    return f"{count} {noun}" + ("" if count == 1 else "s")


def summary_stats(values: Iterable[float | None]) -> tuple[float, float, float] | None:
    """(min, mean, max) of the finite values, or None if there are none."""
    finite = [float(v) for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return None
    return min(finite), float(np.mean(finite)), max(finite)


def train_n_objects(run: Run, sweep: Sweep) -> int | None:
    """The object count of the run's training scenes, if all its datasets agree on one."""
    data = run.config.get("data", [])
    counts = set()
    for path in [data] if isinstance(data, str) else data:
        info = sweep.datasets.get(str(path))
        if info is None:
            counts.add(None)
        else:
            counts.add(info.get("config", {}).get("n_objects"))
    if run.base_model == "mlp" and None in counts:
        counts = {run.config["model"].get("n_objects")}  # the mlp only trains on its fixed count
    return counts.pop() if len(counts) == 1 and None not in counts else None


def results_rows(sweep: Sweep) -> list[dict]:
    """One row per run and object count: zero-shot evaluations, else the run's test split."""
    rows = []
    for run in sweep.runs:
        cfg, final = run.config, run.final
        base = {
            "run": run.name,
            "model": run.model,
            "seed": run.seed,
            "split": cfg.get("split"),
            "epochs": cfg.get("epochs"),
            "lr": cfg.get("lr"),
            "batch_size": cfg.get("batch_size"),
            "hidden": cfg["model"].get("hidden"),
            "layers": cfg["model"].get("layers"),
            "train_n_objects": train_n_objects(run, sweep),
            "train_accuracy": final.get("train_accuracy"),
            "test_accuracy": final.get("test_accuracy"),
            "val_accuracy": final.get("val_accuracy"),
        }
        evaluated = _evaluation_rows(run, sweep)
        if evaluated:
            rows += [base | row for row in evaluated]
        else:
            rows.append(base | _test_row(run, base["train_n_objects"]))
    return rows


def _evaluation_rows(run: Run, sweep: Sweep) -> list[dict]:
    """The run's evaluation rows, one per object count (the largest evaluation of a count wins)."""
    best: dict[int, dict] = {}
    for output in run.evaluations:
        for row in output.rows:
            n = int(row["n_objects"])
            if n in best and (best[n].get("n_graphs") or 0) >= (row.get("n_graphs") or 0):
                continue
            best[n] = {
                "n_objects": n,
                "source": "eval",
                "applicable": bool(row["applicable"]),
                "n_graphs": row.get("n_graphs"),
                "accuracy": row.get("accuracy"),
                "loss": row.get("loss"),
                **{c: row.get(c) for c in RECALL_COLUMNS + CONFUSION_COLUMNS},
                "dataset": row.get("dataset"),
                "evaluation": sweep.relative(output.path),
            }
    return [best[n] for n in sorted(best)]


def _test_row(run: Run, n_objects: int | None) -> dict:
    """The run's final test-split figures, standing in for an evaluation at its own object count."""
    last = max((r["epoch"] for r in run.curves), default=None)
    test = next((r for r in run.curves if r["epoch"] == last and r["split"] == "test"), {})
    split_sizes = run.split_sizes
    return {
        "n_objects": n_objects,
        "source": "test",
        "applicable": True,
        "n_graphs": split_sizes.get("test"),
        "accuracy": run.final.get("test_accuracy", test.get("accuracy")),
        "loss": run.final.get("test_loss", test.get("loss")),
        **{c: test.get(c) for c in RECALL_COLUMNS},
        **dict.fromkeys(CONFUSION_COLUMNS),
        "dataset": None,
        "evaluation": None,
    }


def curve_rows(sweep: Sweep, split: str = "test") -> list[dict]:
    """Accuracy per epoch on `split`: one row per run and epoch (figure 6)."""
    return [
        {
            "run": run.name,
            "model": run.model,
            "seed": run.seed,
            "epoch": int(r["epoch"]),
            "accuracy": r["accuracy"],
        }
        for run in sweep.runs
        for r in run.curves
        if r["split"] == split
    ]


def rollout_rows(sweep: Sweep) -> list[dict]:
    """Success per rollout folder, policy and object count, computed from the episodes."""
    owned: list[tuple[Output, Run | None]] = [(o, run) for run in sweep.runs for o in run.rollouts]
    owned += [(o, None) for o in sweep.rollouts]
    rows = []
    for output, run in owned:
        groups: dict[tuple[str, int], list[dict]] = {}
        for episode in output.rows:
            groups.setdefault((str(episode["policy"]), int(episode["n_objects"])), []).append(episode)
        for (policy, n), episodes in sorted(groups.items()):
            rates = headline_rates(
                [bool(e["success"]) for e in episodes],
                [int(e["steps"] or 0) for e in episodes],
                [int(e.get("expert_steps") or 0) for e in episodes],
                [int(e.get("illegal_moves") or 0) for e in episodes],
            )
            rows.append(
                {
                    "rollout": sweep.relative(output.path),
                    "run": run.name if run else None,
                    "model": run.model if run else output.inputs.get("model"),
                    "seed": run.seed if run else None,
                    "policy": policy,
                    "n_objects": n,
                    "episodes": len(episodes),
                    **rates,
                }
            )
    return rows


def dataset_rows(sweep: Sweep) -> list[dict]:
    """The label mix of every dataset the runs used, training sets first."""
    training = set()
    for run in sweep.runs:
        data = run.config.get("data", [])
        training |= {str(d) for d in ([data] if isinstance(data, str) else data)}
    rows = []
    for path, info in sweep.datasets.items():
        row = {"role": "train" if path in training else "eval", "path": path, "found": info is not None}
        if info is not None:
            fraction = info.get("label_fraction", {})
            row |= {
                "n_objects": info.get("config", {}).get("n_objects"),
                "graphs": info.get("counts", {}).get("graphs"),
                "seed": info.get("seed"),
                **{name: fraction.get(name) for name in keys.LABEL_NAMES},
            }
        else:
            row["resolved"] = str(resolve_recorded(path, sweep.root))
        rows.append(row)
    return sorted(rows, key=lambda r: r["role"] != "train")


def to_table(rows: list[dict], schema: pa.Schema) -> pa.Table:
    """`rows` as a table of `schema`; NaN (a class absent from a dataset) stays NaN, None is null."""
    columns = [{name: row.get(name) for name in schema.names} for row in rows]
    return pa.Table.from_pylist(columns, schema=schema)
