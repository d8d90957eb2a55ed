"""pantry's jobs as Ray tasks on a cluster that may lose a node while they run.

Three uses, one task wrapper (`_on_node`):

- `generate_on_ray`: one dataset in shards, each shard a task, merged into the
  bytes that one `pantry generate` writes, checked against the digests the tasks
  reported;
- `train_on_ray`: a sweep of training runs, one task per run, one result per run;
- `RayWorkers`: the executor of `pantry reproduce executor=ray`, in place of the
  local process pool (the same task graph, the same bytes).

Why a lost node loses nothing: a task whose node dies is run again elsewhere
(Ray's `max_retries`, which covers a dead worker or node, not an error the job
raises). Every job writes its output through `pantry.outputs` (a staging folder,
swapped in whole by a rename), so the killed attempt left at most a staging
folder whose owner lock died with it, and the retry clears it and starts over.
Every job is a function of its config and seed (each shard and block its own
random stream), so the retry writes the same bytes; and every job first checks
whether its output is already there with the same config, so an attempt that
finished before its node died is not run twice: the retry returns what it wrote.
An interrupted training run resumes from its last checkpoint (the same bytes as
an uninterrupted run, tests/train/test_train.py).

The nodes must see the driver's file system at the same path (one machine, or a
shared file system on a cluster): each task works in the driver's folder.
"""

from __future__ import annotations

import concurrent.futures as futures
import contextlib
import dataclasses
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from pantry import outputs
from pantry.config import GenerateConfig, TrainConfig
from pantry.errors import OutputBusy, PantryError
from pantry.reproduce.protocol import Workers

# How long a retried task waits for an attempt it replaces that still holds its output's
# lock (a node cut off from the cluster but alive) before it gives up with that error.
BUSY_WAIT_S = 600.0
# Tests only: a folder holding a file named after a Ray node id makes every task on that
# node stop just before it swaps its finished output in (`pantry.outputs`' "staged"
# point), marking `held-<pid>` there first: the worst moment for the node to die.
HOLD_ENV = "PANTRY_RAY_HOLD"


@contextlib.contextmanager
def ray_session(address: str = "", num_cpus: int | None = None) -> Iterator[object]:
    """The `ray` module, connected: to the cluster at `address` ("auto": the one running
    here), or to a new one on this machine with `num_cpus` CPUs, shut down at the end.
    A session already connected (a test's cluster) is used as it is and left open."""
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        init_ray(ray, address, num_cpus)
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def import_ray():
    try:
        import ray
    except ImportError:
        raise PantryError(
            "executor=ray needs Ray: pip install -e '.[ray]' (make setup installs it)"
        ) from None
    return ray


def init_ray(ray, address: str = "", num_cpus: int | None = None) -> None:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage reports from this machine
    if address:
        ray.init(address=address, log_to_driver=True)
    else:  # a cluster of this machine for this command: no dashboard, its start-up is the cost
        ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=True)


def _on_node(cwd: str, function: Callable, *args: object) -> object:
    """Run `function(*args)` in a Ray worker, in the driver's folder."""
    os.chdir(cwd)
    _arm_hold()
    deadline = time.monotonic() + BUSY_WAIT_S
    while True:
        try:
            return function(*args)
        except OutputBusy:
            # the attempt this one replaces still writes there: when it lets go, its output
            # is either whole (and this job finds it done) or cleared for this one to write
            if time.monotonic() > deadline:
                raise
            time.sleep(1.0)


def _arm_hold() -> None:
    hold = os.environ.get(HOLD_ENV)
    if not hold:
        return
    import ray

    if not (Path(hold) / ray.get_runtime_context().get_node_id()).exists():
        return

    def stop(point: str) -> None:
        if point == "staged":
            (Path(hold) / f"held-{os.getpid()}").write_text(point)
            while True:  # until the node dies with this process
                time.sleep(60)

    outputs.kill_hook = stop


def remote(ray, retries: int):
    """`_on_node` as a Ray task of one CPU, retried `retries` times when its node or worker
    dies; spread over the nodes, so that the shards of one job do not queue on one."""
    return ray.remote(_on_node).options(num_cpus=1, max_retries=retries, scheduling_strategy="SPREAD")


def _shard(cfg: GenerateConfig) -> dict[str, str]:
    """Write one shard (or find it written) and return its files' sha256 digests."""
    from pantry.dataset import ensure_dataset

    info, _ = ensure_dataset(cfg)
    return dict(info["sha256"])


def shard_configs(cfg: GenerateConfig, num_shards: int, shard_root: str | Path) -> list[GenerateConfig]:
    """The `num_shards` shards of `cfg`'s dataset, shard k into `shard_root`/k."""
    return [
        dataclasses.replace(
            cfg, shard=k, num_shards=num_shards, out=str(Path(shard_root) / str(k)), workers=1, progress=False
        )
        for k in range(num_shards)
    ]


def generate_on_ray(
    cfg: GenerateConfig, num_shards: int, shard_root: str | Path, retries: int = 3, address: str = ""
) -> dict:
    """`cfg`'s dataset into `cfg.out`, generated as `num_shards` Ray tasks into
    `shard_root`/k and merged; returns the merged dataset's info."""
    from pantry.dataset.shards import merge_shards

    shards = shard_configs(cfg, num_shards, shard_root)
    with ray_session(address) as ray:
        task = remote(ray, retries)
        digests = ray.get([task.remote(os.getcwd(), _shard, shard) for shard in shards])
    return merge_shards([s.out for s in shards], cfg.out, cfg.overwrite, expected=digests)


def _train_run(cfg: TrainConfig) -> dict:
    """Train one run (or find it trained); an attempt killed after a checkpoint is resumed."""
    from pantry.train.loop import train
    from pantry.train.state import resumable

    return train(resumable(cfg))


def train_on_ray(runs: list[TrainConfig], retries: int = 3, address: str = "") -> list[dict]:
    """Every run as a Ray task, each into its own `out`; their final metrics, in order."""
    outs = [str(Path(run.out).resolve()) for run in runs]
    if len(set(outs)) != len(outs):
        raise PantryError("two of the runs to train share one out folder: each run needs its own")
    with ray_session(address) as ray:
        task = remote(ray, retries)
        return ray.get([task.remote(os.getcwd(), _train_run, run) for run in runs])


class RayWorkers(Workers):
    """`Workers` whose jobs are Ray tasks: `pantry reproduce executor=ray`.

    Connects (or starts a cluster of this machine with `num_cpus` CPUs) when the first
    job comes, so an up-to-date protocol never touches Ray; as many jobs in flight as
    the cluster has CPUs, in the same priority order as the local pool.
    """

    def __init__(
        self,
        address: str = "",
        retries: int = 3,
        on_start: Callable[[], None] | None = None,
        num_cpus: int | None = None,
    ) -> None:
        super().__init__(1, on_start)
        self.address, self.retries, self.num_cpus = address, retries, num_cpus
        self._ray = None
        self._started = False
        self._task = None

    def _connect(self):
        if self._ray is None:
            ray = import_ray()
            if not ray.is_initialized():
                init_ray(ray, self.address, self.num_cpus)
                self._started = True
            self._ray, self._task = ray, remote(ray, self.retries)
            if self.on_start is not None:
                on_start, self.on_start = self.on_start, None
                on_start()
        return self._ray

    def start(self) -> None:
        self._connect()

    def inline(self, jobs: int | None = None) -> bool:
        return False  # every job is a task: a node of the cluster may be all there is

    def slots(self) -> int:
        if self._ray is None:  # nothing in flight yet: one slot admits the first job
            return 1
        return max(1, int(self._ray.cluster_resources().get("CPU", 1)))

    def _executor(self) -> RayWorkers:
        self._connect()
        return self

    def submit(self, function: Callable, *args: object) -> futures.Future:
        """`function(*args)` as a task; its future, as a process pool's `submit` gives."""
        self._connect()
        return self._task.remote(os.getcwd(), function, *args).future()

    def map(self, function: Callable, jobs: list, current: Callable | None = None) -> list:
        results: list = [current(job) if current else None for job in jobs]
        todo = [i for i, r in enumerate(results) if r is None]
        pending = {i: self.submit(function, jobs[i]) for i in todo}
        for i, future in pending.items():
            results[i] = future.result()
        return results

    def close(self) -> None:
        if self._started and self._ray is not None:
            self._ray.shutdown()
        self._ray, self._started, self._task = None, False, None
