"""Worker processes read Parquet after this process has used Arrow's thread pool.

A fork of a process whose Arrow pool has threads hangs at its first threaded read;
pantry's pools start their workers with `pantry.processes.worker_context`, the start
method every multiprocessing path in pantry takes (tests check each uses it).
"""

from __future__ import annotations

import inspect
import multiprocessing
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pantry.processes import only_thread, worker_context

ROWS = 50_000


def _rows(path: str) -> int:
    return pq.read_table(path, use_threads=True).num_rows  # a threaded read, as pantry's readers do


def test_workers_read_parquet_after_the_parent_used_arrow_threads(tmp_path: Path) -> None:
    path = tmp_path / "t.parquet"
    table = pa.table({"x": np.arange(ROWS), "y": np.arange(ROWS) * 0.5})
    pq.write_table(table, path, row_group_size=5_000)  # ten row groups: a read on several threads
    assert _rows(str(path)) == ROWS  # this process's Arrow pool now has its threads
    context = worker_context()
    assert context.get_start_method() in ("forkserver", "spawn")  # never a fork of this process
    with context.Pool(2) as pool:
        counts = pool.map_async(_rows, [str(path)] * 4).get(timeout=120)  # a hang fails, not waits
    assert counts == [ROWS] * 4


def test_every_pool_in_pantry_starts_its_workers_with_worker_context() -> None:
    import pantry.dataset.generate as generate
    import pantry.reproduce.protocol as protocol

    for module in (generate, protocol):
        source = inspect.getsource(module)
        assert "worker_context(" in source and 'get_context("fork' not in source, module.__name__
    assert multiprocessing.get_start_method(allow_none=True) in (None, "fork", "forkserver", "spawn")


def test_only_thread_sees_native_threads(tmp_path: Path) -> None:
    path = tmp_path / "t.parquet"
    pq.write_table(pa.table({"x": np.arange(ROWS)}), path, row_group_size=5_000)
    _rows(str(path))
    tasks = len(list(Path("/proc/self/task").iterdir())) if Path("/proc/self/task").is_dir() else 1
    assert only_thread() is (tasks == 1)
