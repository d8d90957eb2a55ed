"""`write_report`: a sweep folder in, results tables, figures and REPORT.md out."""

from __future__ import annotations

import json
import os
import pickle
import statistics
from pathlib import Path

from pantry import keys
from pantry.errors import PantryError
from pantry.outputs import check_out, commit_output
from pantry.parquet import parquet_bytes
from pantry.processes import only_thread
from pantry.provenance import provenance_json
from pantry.report import figures as draw
from pantry.report.beyond import beyond_section, learning_curve_rows
from pantry.report.collect import collect_sweep, ordered_models
from pantry.report.markdown import render
from pantry.report.sim import sim_section
from pantry.report.tables import (
    RESULTS_SCHEMA,
    ROLLOUTS_SCHEMA,
    curve_rows,
    results_rows,
    rollout_rows,
    to_table,
)

FIGURES_DIR = "figures"
FIGURE_FILES = {
    "fig6": "fig6_test_accuracy.png",
    "fig5": "fig5_zero_shot.png",
    "confusion": "confusion.png",
    "rollout": "rollout_success.png",
    "curve": "learning_curve.png",
    "steps": "rollout_steps.png",
}


def _wide_csv(points: dict[tuple[str, int], list[float]]) -> str:
    """A CSV with one line per object count and one column per model or policy (a line in `dvc plots`)."""
    names = ordered_models({name for name, _ in points})
    counts = sorted({n for _, n in points})
    lines = [",".join([keys.N_OBJECTS, *names])]
    for n in counts:
        cells = [repr(statistics.fmean(points[(m, n)])) if (m, n) in points else "" for m in names]
        lines.append(",".join([str(n), *cells]))
    return "\n".join(lines) + "\n"


def object_count_csv(results: list[dict]) -> str:
    """Mean zero-shot accuracy over seeds per model and object count (evaluations only)."""
    points: dict[tuple[str, int], list[float]] = {}
    for row in results:
        if row["source"] == "eval" and row["applicable"] and row["accuracy"] is not None:
            points.setdefault((row["model"], int(row["n_objects"])), []).append(row["accuracy"])
    return _wide_csv(points)


def rollout_success_csv(rollouts: list[dict]) -> str:
    """Success rate per policy and object count (mean over the rollout folders of a pair)."""
    points: dict[tuple[str, int], list[float]] = {}
    for row in rollouts:
        points.setdefault((row["policy"], int(row["n_objects"])), []).append(row["success_rate"])
    return _wide_csv(points)


def headline_metrics(results: list[dict], rollouts: list[dict]) -> dict:
    """The report's metrics.json: a few numbers per stage, the columns `dvc exp show` compares.

    Per model, the mean over its runs of the final test accuracy (train) and of the accuracy
    at the largest object count it was evaluated on (evaluate, zero-shot); per policy and
    object count, the mean success rate (rollout). Every other figure stays in the run's own
    metrics.json and in results.parquet: one column per seed and per count would bury these.
    """
    test: dict[str, dict[str, float]] = {}
    largest: dict[str, dict[int, list[float]]] = {}
    for row in results:
        if row["test_accuracy"] is not None:
            test.setdefault(row["model"], {})[row["run"]] = row["test_accuracy"]
        if row["source"] == "eval" and row["applicable"] and row["accuracy"] is not None:
            largest.setdefault(row["model"], {}).setdefault(int(row["n_objects"]), []).append(row["accuracy"])
    success: dict[tuple[str, int], list[float]] = {}
    for row in rollouts:
        if row["success_rate"] is not None:
            success.setdefault((row["policy"], int(row["n_objects"])), []).append(row["success_rate"])
    metrics: dict[str, dict[str, float]] = {}
    if test:
        metrics["test_accuracy"] = {m: statistics.fmean(test[m].values()) for m in ordered_models(test)}
    if largest:
        metrics["accuracy_at_largest_n"] = {
            m: statistics.fmean(largest[m][max(largest[m])]) for m in ordered_models(largest)
        }
    if success:
        metrics["rollout_success"] = {
            f"{p}_n{n}": statistics.fmean(v) for (p, n), v in sorted(success.items())
        }
    return metrics


def _rendered(drawn: dict) -> tuple[dict, dict]:
    """The PNG and the SVG bytes of each figure (None where the figure is None).

    Rendering is most of a report's time. Where this process can fork safely (a POSIX
    system, no other thread, native ones included: pantry.processes), a child renders every other figure while this process
    renders the rest, each figure its PNG and then its SVG as one process alone would
    (the SVG's layout follows the PNG's drawing), so the bytes are the same, on two cores.
    If the child fails, this process renders its figures too.
    """
    figures = [(k, fig) for k, fig in drawn.items() if fig is not None]
    theirs, ours = figures[1::2], figures[0::2]
    done: dict = {}
    if hasattr(os, "fork") and only_thread() and theirs:  # no Arrow or torch pool to fork
        reader, writer = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: its figures down the pipe, then out without the parent's cleanup
            code = 1
            try:
                os.close(reader)
                data = pickle.dumps(_both(theirs))
                with os.fdopen(writer, "wb") as pipe:
                    pipe.write(data)
                code = 0
            finally:
                os._exit(code)
        os.close(writer)
        try:
            done |= _both(ours)
        finally:  # the child reaped even when this side fails (it exits once its pipe closes)
            with os.fdopen(reader, "rb") as pipe:
                data = pipe.read()
            _, status = os.waitpid(pid, 0)
        if status == 0 and data:
            done |= pickle.loads(data)
    for key, fig in figures:
        if key not in done:
            done |= _both([(key, fig)])
    none = (None, None)
    return {k: done.get(k, none)[0] for k in drawn}, {k: done.get(k, none)[1] for k in drawn}


def _both(figures: list) -> dict:
    """{key: (PNG bytes, SVG bytes)}, each figure drawn to PNG first, as the report always has."""
    return {key: (draw.png_bytes(fig), draw.svg_bytes(fig)) for key, fig in figures}


def write_report(sweep: str | Path, out: str | Path, overwrite: bool = False) -> dict:
    """Gather every run under `sweep` and write results.parquet, figures/ and REPORT.md into `out`.

    Everything is computed before the first file is written, and the files are
    committed together (pantry.outputs), so a failed report leaves an earlier one whole.
    A report of the same sweep is refreshed; one of another sweep needs `overwrite`.
    Returns what was written: run and row counts, paths, figures left out and why.
    """
    config = {"sweep": str(Path(sweep).resolve())}
    existing = check_out(out, "report")  # before the work: OUT must be free or a report
    if existing is not None and existing.config != config and not overwrite:
        raise PantryError(
            f"out={str(out)!r} already holds a report of another sweep; pass overwrite=true to replace it"
        )
    found = collect_sweep(sweep)
    out = Path(out)
    # Read back through the table so REPORT.md formats exactly the values results.parquet holds.
    results_table = to_table(results_rows(found), RESULTS_SCHEMA)
    results = results_table.to_pylist()
    rollouts_table = to_table(rollout_rows(found), ROLLOUTS_SCHEMA)
    rollouts = rollouts_table.to_pylist()

    drawn = {
        "fig6": draw.fig6_test_accuracy(curve_rows(found)),
        "fig5": draw.fig5_zero_shot(results),
        "confusion": draw.confusion_figure(results),
        "rollout": draw.rollout_success(rollouts),
        "curve": draw.learning_curve(learning_curve_rows(found.root)),  # profile=beyond's
        "steps": draw.rollout_steps(rollouts),  # the beyond section's, beside its closed-loop table
    }
    # Each figure twice: PNG for REPORT.md, SVG for papers and slides (same name, .svg).
    pngs, svgs = _rendered(drawn)
    reasons = {
        "fig6": "no run has a test split in its metrics.parquet",
        "fig5": "no run has a zero-shot evaluation (pantry evaluate)",
        "confusion": "no model has an evaluation at its training object count",
        "rollout": "no rollouts (episodes.parquet) under the sweep",
        "curve": "no learning curve (profile=beyond's curve/learning_curve.parquet)",
        "steps": "no solved rollout episodes",
    }
    linked = {k: f"{FIGURES_DIR}/{FIGURE_FILES[k]}" for k, png in pngs.items() if png is not None}
    # the learning curve is profile=beyond's alone: no note in other reports that it is missing
    skipped = {k: reasons[k] for k, png in pngs.items() if png is None and k not in ("curve", "steps")}
    report = render(found, results, rollouts, linked, skipped)
    beyond = beyond_section(found.root, results, linked.get("curve"), linked.get("steps"))  # profile=beyond's
    report = report.rstrip("\n") + "\n\n" + "\n".join(beyond) if beyond else report
    simulated = sim_section(found.root)  # profile=sim's rollouts under OUT/sim, when it wrote them
    report = report.rstrip("\n") + "\n\n" + "\n".join(simulated) if simulated else report

    files = {keys.RESULTS_FILE: parquet_bytes(results_table)}
    if rollouts:
        files[keys.ROLLOUTS_FILE] = parquet_bytes(rollouts_table)
    for key, png in pngs.items():
        if png is not None:
            path = f"{FIGURES_DIR}/{FIGURE_FILES[key]}"
            files[path] = png
            files[path.rsplit(".", 1)[0] + ".svg"] = svgs[key]
    files[keys.OBJECT_COUNT_CSV] = object_count_csv(results).encode()
    files[keys.ROLLOUT_SUCCESS_CSV] = rollout_success_csv(rollouts).encode()
    files[keys.METRICS_JSON] = (json.dumps(headline_metrics(results, rollouts), indent=2) + "\n").encode()
    files[keys.PROVENANCE_FILE] = provenance_json({"sweep": str(sweep)}).encode()
    files[keys.REPORT_FILE] = report.encode()
    # A fresh folder each time: files an older report had (a figure now skipped) go with it.
    with commit_output(out, "report", overwrite=overwrite, config=config) as staging:
        for name, blob in files.items():
            (staging / name).parent.mkdir(parents=True, exist_ok=True)
            (staging / name).write_bytes(blob)
    written = [out / name for name in files]
    return {
        "sweep": str(found.root),
        "out": str(out),
        "runs": len(found.runs),
        "models": sorted({r.model for r in found.runs}),
        "results_rows": results_table.num_rows,
        "rollout_rows": rollouts_table.num_rows,
        "written": [str(p) for p in written],
        "skipped": skipped,
    }
