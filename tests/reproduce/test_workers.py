"""pantry reproduce's worker pool: started ahead of its first job, one task graph over it."""

from __future__ import annotations

from pantry.reproduce.protocol import Task, Workers


def _constant(value):
    return lambda: value


def test_started_workers_are_forked_before_any_job_and_then_run_the_tasks() -> None:
    started: list[int] = []
    workers = Workers(2, on_start=lambda: started.append(1))
    try:
        workers.start()
        workers.start()  # a second call starts nothing more
        workers._starting.join()  # the starting thread returns once both workers answered
        assert len(workers._pool._processes) == 2
        assert started == []  # the report's warm-up waits for this process's first job
        first = Task("s", abs, _constant(-3))
        second = Task("s", abs, _constant(-4), after=(first,))
        lines: list[str] = []
        workers.run([second, first], lines.append)
        assert (first.result, second.result) == (3, 4)
        # one wall line and one CPU line for the stage, once its last task is done
        assert started == [1] and [line.split("]")[0] for line in lines] == ["[s", "[s, CPU"]
        assert float(lines[1].split("] ")[1].removesuffix(" s")) >= 0
    finally:
        workers.close()
    assert workers._pool is None


def test_one_worker_starts_no_pool() -> None:
    workers = Workers(1)
    workers.start()
    task = Task("s", abs, _constant(-2))
    workers.run([task], lambda _: None)
    assert task.result == 2 and workers._pool is None and workers._starting is None
