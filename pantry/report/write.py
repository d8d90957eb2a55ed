"""`write_report`: a sweep folder in, results tables, figures and REPORT.md out."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pantry import keys
from pantry.atomic import write_bytes, write_text
from pantry.report import figures as draw
from pantry.report.collect import collect_sweep
from pantry.report.markdown import render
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
}


def _parquet_bytes(table: pa.Table) -> bytes:
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    return sink.getvalue().to_pybytes()


def write_report(sweep: str | Path, out: str | Path) -> dict:
    """Gather every run under `sweep` and write results.parquet, figures/ and REPORT.md into `out`.

    Everything is computed before the first file is written, and each file is
    replaced atomically, so a failed report leaves an earlier one whole.
    Returns what was written: run and row counts, paths, figures left out and why.
    """
    found = collect_sweep(sweep)
    out = Path(out)
    # Read back through the table so REPORT.md formats exactly the values results.parquet holds.
    results_table = to_table(results_rows(found), RESULTS_SCHEMA)
    results = results_table.to_pylist()
    rollouts_table = to_table(rollout_rows(found), ROLLOUTS_SCHEMA)
    rollouts = rollouts_table.to_pylist()

    pngs = {
        "fig6": draw.fig6_test_accuracy(curve_rows(found)),
        "fig5": draw.fig5_zero_shot(results),
        "confusion": draw.confusion_figure(results),
        "rollout": draw.rollout_success(rollouts),
    }
    reasons = {
        "fig6": "no run has a test split in its metrics.parquet",
        "fig5": "no run has a zero-shot evaluation (pantry evaluate)",
        "confusion": "no model has an evaluation at its training object count",
        "rollout": "no rollouts (episodes.parquet) under the sweep",
    }
    linked = {k: f"{FIGURES_DIR}/{FIGURE_FILES[k]}" for k, png in pngs.items() if png is not None}
    skipped = {k: reasons[k] for k, png in pngs.items() if png is None}
    report = render(found, results, rollouts, linked, skipped)

    written = [write_bytes(out / keys.RESULTS_FILE, _parquet_bytes(results_table))]
    if rollouts:
        written.append(write_bytes(out / keys.ROLLOUTS_FILE, _parquet_bytes(rollouts_table)))
    else:
        (out / keys.ROLLOUTS_FILE).unlink(missing_ok=True)  # an older report's table would now be wrong
    for key, png in pngs.items():
        path = out / FIGURES_DIR / FIGURE_FILES[key]
        if png is None:
            path.unlink(missing_ok=True)
        else:
            written.append(write_bytes(path, png))
    written.append(write_text(out / keys.REPORT_FILE, report))  # last: the report links the rest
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
