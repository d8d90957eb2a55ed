"""REPORT.md's beyond-the-paper section (profile=beyond): accuracy per object count of every
model side by side, the closed loop per policy with where failures come from, plans against
the shortest, the expert's intermediate strategies, and the wall time per stage.

Each table is drawn from files the protocol wrote: results.parquet rows, the rollouts'
metrics.json, OUT/optimal/*.parquet and OUT/stage_seconds.json; a missing file leaves its
table out.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow.parquet as pq

from pantry import keys
from pantry.provenance import read_provenance
from pantry.report.markdown import percent, ratio, table
from pantry.report.tables import summary_stats


def variant(run: str) -> str:
    """The conf/model option a run was trained with, from its folder (train/<option>_s<seed>)."""
    return run.rsplit("/", 1)[-1].rsplit("_s", 1)[0]


def accuracy_lines(results: list[dict]) -> list[str]:
    rows = [r for r in results if r["source"] == "eval" and r["applicable"] and r["accuracy"] is not None]
    if not rows:
        return []
    models = sorted({variant(r["run"]) for r in rows})
    counts = sorted({r["n_objects"] for r in rows})
    body = []
    for n in counts:
        cells = []
        for m in models:
            stats = summary_stats(
                r["accuracy"] for r in rows if r["n_objects"] == n and variant(r["run"]) == m
            )
            cells.append(
                "–" if stats is None else f"{percent(stats[1])} ({percent(stats[0])}–{percent(stats[2])})"
            )
        body.append([n, *cells])
    seeds = {m: len({r["seed"] for r in rows if variant(r["run"]) == m}) for m in models}
    return [
        "### Fresh-state accuracy per object count, every model",
        "",
        "Mean (min–max) over seeds of the per-object accuracy on fresh states (new episodes, "
        f"another seed); seeds per model: {', '.join(f'{m} {k}' for m, k in seeds.items())}.",
        "",
        *table(["objects", *models], body),
    ]


def rollout_lines(sweep: Path, figure: str | None = None) -> list[str]:
    found = []
    for path in sorted(sweep.glob("train/*/rollout_*/" + keys.METRICS_JSON)):
        # metrics.json holds the numbers; what was rolled out (policy, objects) is in provenance.json
        metrics = json.loads(path.read_text()) | read_provenance(path.parent).get("inputs", {})
        found.append((variant(path.parent.parent.name), metrics))
    if not found:
        return []
    body = []
    for model, m in sorted(found, key=lambda f: (f[1]["policy"], f[1]["n_objects"])):
        outcomes = m.get("outcomes", {})
        failures = ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items()) if k != "solved" and v) or "–"
        body.append(
            [
                m["policy"],
                model,
                m["n_objects"],
                m["episodes"],
                percent(m["success_rate"]),
                ratio(m.get("mean_steps_ratio")),
                percent(m.get("illegal_move_rate")),
                failures,
            ]
        )
    header = ["policy", "model", "objects", "episodes", "success", "steps / expert", "illegal", "failures"]
    return [
        "### Closed loop per policy and object count",
        "",
        "*failures*: episodes per outcome other than solved (loop: the step budget ran out after "
        "a state came back; step_budget: without one; illegal_move: the world refused a move; "
        "no_move: no legal move left). *steps / expert*: over solved episodes, on the same "
        "scenes as the expert's.",
        "",
        *([f"![steps against the expert]({figure})", ""] if figure else []),
        *table(header, body),
    ]


def _mean(values: list[float]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return sum(finite) / len(finite) if finite else None


def optimal_lines(sweep: Path) -> list[str]:
    path = sweep / "optimal" / "plan_lengths.parquet"
    if not path.is_file():
        return []
    rows = pq.read_table(path).to_pylist()
    fixed = ("expert_steps", "optimal_steps")
    policies = sorted(k.removesuffix("_steps") for k in rows[0] if k.endswith("_steps") and k not in fixed)
    body = []
    for n in sorted({r["n_objects"] for r in rows}):
        mine = [r for r in rows if r["n_objects"] == n and r["optimal_steps"]]
        cells = [n, len(mine)]
        cells.append(ratio(_mean([r["expert_steps"] / r["optimal_steps"] for r in mine])))
        cells.append(percent(_mean([float(r["expert_steps"] > r["optimal_steps"]) for r in mine])))
        cells.append(f"{_mean([r['expert_parkings'] for r in mine]) or 0:.2f}")
        for p in policies:
            solved = [r for r in mine if r[f"{p}_steps"] is not None]
            cells.append(
                f"{ratio(_mean([r[f'{p}_steps'] / r['optimal_steps'] for r in solved]))} ({len(solved)} solved)"
            )
        body.append(cells)
    header = [
        "objects",
        "scenes",
        "expert / optimal",
        "expert longer",
        "expert parkings",
        *(f"{p} / optimal" for p in policies),
    ]
    return [
        "### Plans against the shortest (n ≤ 6)",
        "",
        "Shortest plans by A* over moves to goals and to the expert's intermediate poses "
        "(staging and nearest free), each checked by the transition function "
        "(`pantry.expert.optimal`). *expert longer*: share of scenes where the expert's plan "
        "has more moves than the shortest; the extra moves are parkings a better order avoids.",
        "",
        *table(header, body),
    ]


def strategy_lines(sweep: Path) -> list[str]:
    path = sweep / "optimal" / "strategies.parquet"
    if not path.is_file():
        return []
    rows = pq.read_table(path).to_pylist()
    body = []
    for n in sorted({r["n_objects"] for r in rows}):
        for strategy in ("staging", "nearest_free"):
            mine = [r for r in rows if r["n_objects"] == n and r["strategy"] == strategy]
            if mine:
                steps, metres = _mean([r["steps"] for r in mine]), _mean([r["travel_m"] for r in mine])
                body.append([n, strategy, len(mine), f"{steps:.2f}", f"{metres:.2f}"])
    return [
        "### The expert's intermediate poses: staging strip against nearest free",
        "",
        *table(["objects", "strategy", "scenes", "mean steps", "mean travel (m)"], body),
    ]


def learning_curve_rows(sweep: Path) -> list[dict]:
    """OUT/curve/learning_curve.parquet's rows (model, train_states, n_objects, accuracy, epochs)."""
    path = sweep / keys.CURVE_DIR / keys.LEARNING_CURVE_FILE
    return pq.read_table(path).to_pylist() if path.is_file() else []


def curve_lines(sweep: Path, figure: str | None = None) -> list[str]:
    rows = learning_curve_rows(sweep)
    if not rows:
        return []
    counts = sorted({r["n_objects"] for r in rows})
    body = []
    for model in sorted({r["model"] for r in rows}):
        for states in sorted({r["train_states"] for r in rows if r["model"] == model}):
            mine = {r["n_objects"]: r for r in rows if r["model"] == model and r["train_states"] == states}
            epochs = next(iter(mine.values()))["epochs"]
            body.append(
                [model, states, epochs, *(percent(mine[n]["accuracy"]) if n in mine else "–" for n in counts)]
            )
    shown = [f"![learning curve]({figure})", ""] if figure else []
    return [
        "### Learning curve",
        "",
        "Fresh-state accuracy of seed 0 against the number of states generated for training "
        "(every count 1–10, the same share each; 70 % of them form the training split); smaller "
        "sets train for more epochs (about the largest's optimiser steps, at most 4x its epochs).",
        "",
        *shown,
        *table(["model", "training states", "epochs", *(f"n={n}" for n in counts)], body),
    ]


def timing_lines(sweep: Path) -> list[str]:
    path = sweep / "stage_seconds.json"
    if not path.is_file():
        return []
    seconds = json.loads(path.read_text())
    return [
        "### Wall time per stage",
        "",
        *table(["stage", "seconds"], [[k, f"{v:.1f}"] for k, v in seconds.items()]),
    ]


def beyond_section(
    sweep: Path, results: list[dict], curve_figure: str | None = None, steps_figure: str | None = None
) -> list[str]:
    """The section's lines, or none when the sweep holds nothing beyond the paper's protocol."""
    parts = [optimal_lines(sweep), strategy_lines(sweep), curve_lines(sweep, curve_figure)]
    if not any(parts) and not (sweep / "stage_seconds.json").is_file():
        return []
    parts = [accuracy_lines(results), rollout_lines(sweep, steps_figure), *parts, timing_lines(sweep)]
    lines = ["## Beyond the paper", ""]
    for part in parts:
        lines += part
    return lines
