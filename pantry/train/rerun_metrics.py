"""Per-epoch training metrics to Rerun: `metrics/<split>/<name>` on the `epoch` timeline."""

from __future__ import annotations

import math
import os
import socket
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import urlparse

from pantry.errors import PantryError
from pantry.keys import ENTITY_METRICS as METRICS_ROOT
from pantry.keys import TIMELINE_EPOCH as EPOCH_TIMELINE

if TYPE_CHECKING:
    import rerun as rr
    import rerun.blueprint as rrb

APPLICATION_ID = "pantry_train"
CONNECT_TIMEOUT_S = 2.0


def check_reachable(url: str) -> None:
    """For rerun=connect: fail at once, before any training, when nothing listens at `url`.

    The Rerun SDK buffers silently for a dead address and would only fail (or hang)
    when the run flushes at its end.
    """
    parsed = urlparse(url)
    if not parsed.hostname or parsed.port is None:
        raise PantryError(
            f"rerun_url={url!r} names no host and port (e.g. rerun+http://127.0.0.1:9876/proxy)"
        )
    try:
        socket.create_connection((parsed.hostname, parsed.port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise PantryError(
            f"rerun=connect: nothing listens at {parsed.hostname}:{parsed.port} "
            f"({err.strerror or err}); start a Rerun viewer there, or use rerun=save"
        ) from None


def metric_path(split: str, name: str) -> str:
    return f"{METRICS_ROOT}/{split}/{name}"


def blueprint(metric_names: list[str]) -> rrb.Blueprint:
    """One time-series view per metric, each showing every split."""
    import rerun.blueprint as rrb

    views = [
        rrb.TimeSeriesView(name=name, origin=f"/{METRICS_ROOT}", contents=f"/{METRICS_ROOT}/*/{name}")
        for name in metric_names
    ]
    return rrb.Blueprint(rrb.Grid(*views), collapse_panels=True)


class MetricsStream:
    """Sends epoch rows to Rerun (`mode` save, spawn or connect) or nowhere (`off`).

    `save` records into a temporary file beside `path` and renames it on close, so
    a killed run never leaves a truncated `.rrd` under the final name.
    """

    def __init__(self, mode: str, path: Path, metric_names: list[str], url: str, recording_id: str) -> None:
        self.mode, self.path = mode, path
        self.rec: rr.RecordingStream | None = None
        if mode == "off":
            return  # rerun is imported only here: a run with rerun=off never loads it
        import rerun as rr

        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
        bp = blueprint(metric_names)
        self._tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
        try:
            if mode == "save":
                self.rec.save(self._tmp, default_blueprint=bp)
            elif mode == "spawn":
                self.rec.spawn(default_blueprint=bp)
            elif mode == "connect":
                self.rec.connect_grpc(url, default_blueprint=bp)
        except Exception as err:  # rerun raises plain exceptions for sinks it cannot open
            raise PantryError(
                f"rerun={mode}: cannot open the Rerun sink: {str(err).splitlines()[0]}"
            ) from None

    def log_epoch(self, epoch: int, split: str, row: dict[str, float]) -> None:
        if self.rec is None:
            return
        import rerun as rr

        self.rec.set_time(EPOCH_TIMELINE, sequence=epoch)
        for name, value in row.items():
            if not math.isnan(value):
                self.rec.log(metric_path(split, name), rr.Scalars(value))

    def close(self) -> None:
        if self.rec is None:
            return
        self.rec.flush()
        self.rec.disconnect()
        if self.mode == "save":
            os.replace(self._tmp, self.path)
        self.rec = None
