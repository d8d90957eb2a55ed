"""A sweep's training metrics in one Rerun recording, one entity path per run.

    pantry replay runs/paper_fig6 --save curves.rrd

Every run folder under the sweep (one holding metrics.parquet) becomes
`training/<run>/<split>/<metric>` on the `epoch` timeline, so the seeds of a model
overlay in one plot instead of sitting in one recording each (train.rrd).
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import rerun as rr

from pantry import keys
from pantry.atomic import temporary_path
from pantry.errors import PantryError
from pantry.replay.blueprint import training_blueprint


def find_runs(sweep: str | Path) -> list[Path]:
    """Run folders under `sweep` (holding metrics.parquet), in path order."""
    return sorted(p.parent for p in Path(sweep).rglob(keys.METRICS_PARQUET))


def run_entity(sweep: Path, run: Path) -> str:
    """`training/<run>`, each folder of the run's path below the sweep one escaped part."""
    parts = run.relative_to(sweep).parts or (run.name,)
    return "/".join([keys.ENTITY_TRAINING, *(rr.escape_entity_path_part(p) for p in parts)])


def log_training(rec: rr.RecordingStream, sweep: str | Path) -> dict[str, int]:
    """Log every run's metrics.parquet; returns {entity path of the run: rows logged}."""
    sweep = Path(sweep)
    runs = find_runs(sweep)
    if not runs:
        raise PantryError(f"{sweep}: no training runs (no {keys.METRICS_PARQUET}) below it")
    logged = {}
    for run in runs:
        try:
            rows = pq.read_table(run / keys.METRICS_PARQUET).to_pylist()
        except (pa.ArrowException, OSError) as err:
            raise PantryError(f"{run / keys.METRICS_PARQUET}: not a readable metrics table: {err}") from None
        entity = run_entity(sweep, run)
        for row in rows:
            rec.set_time(keys.TIMELINE_EPOCH, sequence=int(row["epoch"]))
            for name, value in row.items():
                if name not in ("epoch", keys.SPLIT) and isinstance(value, float):
                    rec.log(f"{entity}/{row[keys.SPLIT]}/{name}", rr.Scalars(value))
        logged[entity] = len(rows)
    return logged


def save_training_rrd(sweep: str | Path, path: str | Path) -> dict[str, int]:
    """Write the sweep's training metrics and their blueprint to an `.rrd` file, atomically."""
    rec = rr.RecordingStream(keys.RERUN_APP_ID)
    entities = [run_entity(Path(sweep), run) for run in find_runs(sweep)]
    with temporary_path(path) as tmp:
        rec.save(tmp, default_blueprint=training_blueprint(entities))
        logged = log_training(rec, sweep)
        rec.flush()
        rec.disconnect()
    return logged
