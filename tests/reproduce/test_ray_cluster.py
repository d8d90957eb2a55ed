"""A real multi-node Ray cluster that loses a node while its tasks run (pantry.reproduce.on_ray).

`ray.cluster_utils.Cluster` starts a head and worker nodes on this machine, each a
raylet of its own with its own worker processes. Each test adds one more node,
marks it (pantry.reproduce.on_ray.HOLD_ENV) so that its tasks stop with their
output staged but not yet swapped in, waits until one of them has stopped there,
and removes the node (`cluster.remove_node`: its raylet and workers are killed).
The work must still finish, with the bytes of the same work done on one machine
in this process, one output per shard or run and nothing half-written left.
"""

from __future__ import annotations

import concurrent.futures as futures
import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from pantry import keys
from pantry.reproduce.on_ray import HOLD_ENV, generate_on_ray, train_on_ray
from tests.conftest import generate_config

if os.environ.get("CI"):  # `make setup` installs the ray extra: on CI a missing Ray is a broken set-up
    import ray
else:  # a venv made by hand without the extra
    ray = pytest.importorskip("ray")

NODE = {"num_cpus": 1, "object_store_memory": 80 * 2**20}  # one task at a time per node
# Notice a dead node within about a second (the default health check waits ~30 s).
FAST_FAILURE = {
    "health_check_initial_delay_ms": 0,
    "health_check_period_ms": 300,
    "health_check_failure_threshold": 3,
}
WAIT_S = 300  # for a held task or the whole job: only a hang reaches it


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A head and one worker node (one CPU each), this process their driver."""
    from ray.cluster_utils import Cluster

    hold = tmp_path_factory.mktemp("hold")
    # the nodes' processes inherit these: the hold folder, no usage reports, and a node's start
    # may take minutes on a loaded machine (30 s by default)
    env = {HOLD_ENV: str(hold), "RAY_USAGE_STATS_ENABLED": "0", "RAY_raylet_start_wait_time_s": "300"}
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    head = {**NODE, "include_dashboard": False, "_system_config": FAST_FAILURE}
    c = Cluster(initialize_head=True, head_node_args=head)
    session = Path(c.head_node.get_session_dir_path()).name
    try:
        c.add_node(**NODE)
        c.wait_for_nodes()
        ray.init(address=c.address, log_to_driver=False)
        yield c, hold
    finally:
        ray.shutdown()
        c.shutdown()
        for k, v in saved.items():
            os.environ.pop(k) if v is None else os.environ.__setitem__(k, v)
    assert _ray_processes(session) == [], "Ray processes left running"


def _ray_processes(session: str, wait_s: float = 20.0) -> list[str]:
    """Command lines of live processes of this cluster's session (workers name its sockets)."""
    deadline = time.monotonic() + wait_s
    while True:
        found = []
        for pid in os.listdir("/proc"):
            if pid.isdigit():
                try:
                    line = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
                except OSError:
                    continue
                if session in line:
                    found.append(line[:200])
        if not found or time.monotonic() > deadline:
            return found
        time.sleep(0.5)


def _alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie does not: its parent, the raylet, died first and
    nothing may reap it here)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def lose_a_node_during(cluster, work: Callable[[], object]) -> object:
    """Run `work` (it submits tasks to the cluster) with one more node, which is removed as
    soon as one of its tasks stands with a finished output not yet swapped in."""
    c, hold = cluster
    doomed = c.add_node(**NODE)
    c.wait_for_nodes()
    (hold / doomed.node_id).write_text("")
    with futures.ThreadPoolExecutor(1) as pool:
        job = pool.submit(work)
        deadline = time.monotonic() + WAIT_S
        while not list(hold.glob("held-*")):
            assert not job.done(), f"finished without a task on the doomed node: {job.exception()}"
            assert time.monotonic() < deadline, "no task stopped on the doomed node"
            time.sleep(0.2)
        (held,) = hold.glob("held-*")
        c.remove_node(doomed, allow_graceful=False)
        result = job.result(timeout=WAIT_S)
    assert not _alive(int(held.name.split("-")[1])), "the held task outlived its node"
    held.unlink()
    return result


def _no_leftovers(folder: Path) -> None:
    """No staging, old or partial files anywhere under `folder`: nothing half-written."""
    left = [p for p in folder.rglob(".*") if p.name != keys.MANIFEST_FILE and p.name != ".gitignore"]
    assert left == [], left


def sharded_generation(cluster, tmp_path: Path, states: int, block_size: int, shards: int) -> None:
    """`states` states of 5 objects in `shards` shards on the cluster, which loses a node,
    against the same dataset written in one go in this process."""
    from pantry.dataset.generate import write_dataset

    size = (f"n_graphs={states}", f"block_size={block_size}", "seed=11", "progress=false")
    cfg = generate_config("n_objects=5", *size)
    whole = write_dataset(tmp_path / "whole", cfg)
    merged_cfg = dataclasses.replace(cfg, out=str(tmp_path / "merged"))
    info = lose_a_node_during(cluster, lambda: generate_on_ray(merged_cfg, shards, tmp_path / "shards"))
    for name in (keys.NODES_FILE, keys.GRAPHS_FILE):
        assert (tmp_path / "merged" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name
    assert info["sha256"] == whole["sha256"] and info["counts"] == whole["counts"]
    assert info["counts"]["graphs"] == states
    # one committed shard per index; in index order their blocks tile the dataset's blocks
    assert sorted(p.name for p in (tmp_path / "shards").iterdir()) == sorted(str(k) for k in range(shards))
    blocks = []
    for k in range(shards):
        shard = json.loads((tmp_path / "shards" / str(k) / keys.INFO_FILE).read_text())
        assert shard["shard"]["index"] == k
        blocks.append(shard["shard"]["blocks"])
    edges = [b for pair in blocks for b in pair]
    assert edges[0] == 0 and edges[-1] == -(-states // block_size)
    assert all(start < stop for start, stop in blocks) and edges[1:-1:2] == edges[2:-1:2]
    _no_leftovers(tmp_path)


def test_sharded_generation_survives_a_lost_node_with_the_single_machine_bytes(cluster, tmp_path) -> None:
    sharded_generation(cluster, tmp_path, states=3000, block_size=250, shards=6)


@pytest.mark.slow
def test_a_million_states_in_shards_survive_a_lost_node(cluster, tmp_path) -> None:
    sharded_generation(cluster, tmp_path, states=1_000_000, block_size=10_000, shards=10)


def training_sweep(cluster, tmp_path: Path, runs: int) -> None:
    """`runs` tiny training runs (seeds 0..runs-1) as tasks of the cluster, which loses a
    node, against the same runs trained one after another in this process."""
    from pantry.cli.app import compose_config, to_schema
    from pantry.dataset.generate import write_dataset
    from pantry.train.loop import train

    data = tmp_path / "n4"
    write_dataset(data, generate_config("n_objects=4", "n_graphs=60", "seed=2", "progress=false"))
    names = [f"gnn_s{seed}" for seed in range(runs)]

    def configs(root: Path) -> list:
        common = [f"data=[{data}]", "epochs=2", "progress=false"]
        return [
            to_schema(compose_config("train", [*common, f"seed={seed}", f"out={root}/gnn_s{seed}"]))
            for seed in range(runs)
        ]

    finals = lose_a_node_during(cluster, lambda: train_on_ray(configs(tmp_path / "sweep")))
    assert [f["seed"] for f in finals] == list(range(runs))  # one result per run, in order
    assert sorted(p.name for p in (tmp_path / "sweep").iterdir()) == sorted(names)  # one folder each
    _no_leftovers(tmp_path / "sweep")
    for run in configs(tmp_path / "plain"):
        train(run)
    for run in names:
        for name in (keys.METRICS_JSON, keys.METRICS_PARQUET, keys.EPOCH_CURVE_CSV):
            swept = (tmp_path / "sweep" / run / name).read_bytes()
            assert swept == (tmp_path / "plain" / run / name).read_bytes(), (run, name)


def test_a_training_sweep_survives_a_lost_node_one_result_per_run(cluster, tmp_path) -> None:
    training_sweep(cluster, tmp_path, runs=4)


@pytest.mark.slow
def test_a_thirty_run_sweep_survives_a_lost_node(cluster, tmp_path) -> None:
    training_sweep(cluster, tmp_path, runs=30)


# profile=smoke, smaller still: two models of one seed, two evaluated counts, two policies
PROTOCOL = [
    "profile=smoke",
    "models=[gnn,baseline]",
    "seeds=[0]",
    "eval_objects=[3,5]",
    "rollout_episodes=2",
    "progress=false",
]


@pytest.mark.slow  # ~3 min of a loaded 2-core machine: two protocols, Ray's workers importing torch
def test_reproduce_on_ray_survives_a_lost_node_with_the_local_bytes(cluster, tmp_path, monkeypatch) -> None:
    from pantry.cli.app import compose_config, to_schema
    from pantry.reproduce.protocol import reproduce

    def protocol(where: str, *more: str) -> dict:
        # relative paths, the same on both sides: the report's tables name the datasets
        (tmp_path / where).mkdir()
        monkeypatch.chdir(tmp_path / where)
        cfg = to_schema(compose_config("reproduce", [*PROTOCOL, "out=protocol", *more]))
        return reproduce(cfg, lambda _: None)

    on_ray = lose_a_node_during(cluster, lambda: protocol("ray", "executor=ray"))
    protocol("local", "jobs=1")
    ray_out, local_out = tmp_path / "ray" / "protocol", tmp_path / "local" / "protocol"
    assert [f["model"] for f in on_ray["finals"]] == ["gnn", "baseline"]
    assert [Path(r).name for r in on_ray["runs"]] == ["gnn_s0", "baseline_s0"]
    assert sorted(p.name for p in (ray_out / "train").iterdir()) == ["baseline_s0", "gnn_s0"]
    _no_leftovers(ray_out)
    compared = [f"report/{keys.RESULTS_FILE}", f"report/{keys.ROLLOUTS_FILE}"]
    for run in ("gnn_s0", "baseline_s0"):
        compared += [f"train/{run}/{name}" for name in (keys.METRICS_JSON, keys.METRICS_PARQUET)]
        compared += [f"train/{run}/eval/{keys.EVALUATION_FILE}"]
    compared += [f"train/gnn_s0/rollout_{p}_n5/{keys.EPISODES_FILE}" for p in ("expert", "masked")]
    for name in compared:
        assert (ray_out / name).read_bytes() == (local_out / name).read_bytes(), name
