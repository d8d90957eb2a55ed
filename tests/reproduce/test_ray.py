"""Sweeps on Ray: `hydra/launcher=ray` runs the jobs as tasks of a local Ray cluster that the
`pantry` process starts itself (`ray.init()`; `address=` joins an existing one)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

from pantry import keys
from tests import warm

if os.environ.get("CI"):
    # `make setup` installs the ray extra: on CI a missing Ray is a broken set-up, not a skip
    import hydra_plugins.hydra_ray_launcher  # noqa: F401
    import ray  # noqa: F401
else:  # a venv made by hand with `pip install -e '.[dev]'` only
    pytest.importorskip("ray")
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")

ROOT = Path(__file__).resolve().parents[2]
# A small local cluster: two workers, no dashboard (it only costs start-up time here).
RAY = [
    "hydra/launcher=ray",
    "+hydra.launcher.ray.init.num_cpus=2",
    "+hydra.launcher.ray.init.include_dashboard=false",
]


def pantry(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    result = warm.pantry(*args, cwd=cwd)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    return result


def test_a_training_sweep_on_a_local_ray_cluster_matches_plain_runs(tmp_path: Path) -> None:
    data = tmp_path / "n5"
    pantry("generate", "n_graphs=40", "seed=0", f"out={data}", "progress=false")
    common = [f"data={data}", "epochs=2", "progress=false"]
    swept = pantry("train", "-m", "seed=0,1", *common, *RAY, f"out={tmp_path}/ray/${{model.name}}_s${{seed}}")
    # piped: the tasks' lines reach the log without terminal colour codes
    assert "(" in swept.stdout + swept.stderr and "\x1b[" not in swept.stdout + swept.stderr
    pantry("train", "seed=1", *common, f"out={tmp_path}/plain")
    # same config and seed: a Ray task writes the bytes a plain run writes
    ray_run = tmp_path / "ray" / "gnn_s1"
    for name in (keys.METRICS_JSON, keys.METRICS_PARQUET, keys.EPOCH_CURVE_CSV):
        assert (ray_run / name).read_bytes() == (tmp_path / "plain" / name).read_bytes(), name
    made = json.loads((ray_run / keys.PROVENANCE_FILE).read_text())
    assert made["stage"] == "train" and "seed=1" in made["overrides"]
    assert (tmp_path / "ray" / "gnn_s0" / keys.CHECKPOINT_FILE).is_file()
    (record,) = (tmp_path / "ray").glob("sweeps/*/multirun.yaml")
    assert "seed=0,1" in record.read_text()


def test_sharded_generation_on_ray_merges_to_the_unsharded_bytes(tmp_path: Path) -> None:
    size = ["n_objects=5", "n_graphs=300", "seed=3", "block_size=50", "progress=false"]
    pantry("generate", "-m", "shard=0,1,2", "num_shards=3", *size, *RAY, f"out={tmp_path}/shards/${{shard}}")
    shards = ",".join(str(tmp_path / "shards" / str(k)) for k in range(3))
    pantry("merge", f"shards=[{shards}]", f"out={tmp_path}/merged")
    pantry("generate", *size, f"out={tmp_path}/whole")
    for name in (keys.NODES_FILE, keys.GRAPHS_FILE):
        assert (tmp_path / "merged" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), name
    made = json.loads((tmp_path / "shards" / "1" / keys.META_DIR / keys.PROVENANCE_FILE).read_text())
    assert "shard=1" in made["overrides"] and made["stage"] == "generate"
