"""One large dataset generated in shards on a local Ray cluster, against generating it in one go.

    python benchmarks/sharded_generation.py                       # 200k states of 5 objects, 4 shards
    python benchmarks/sharded_generation.py --graphs 20000 --shards 2

Times, in the same run and in this order: `pantry generate` of the whole dataset in one process
(workers=1), the same with worker processes on every core (workers=N), then the N shards as one
`pantry generate -m shard=0..` sweep on `hydra/launcher=ray` (a local Ray cluster that the command
starts with as many CPUs as this machine has, as tests/reproduce/test_ray.py does) and their
`pantry merge`. Prints wall seconds of each, the ratios, and whether the merged Parquet files are
byte-identical to the unsharded ones (sha256). The machine is shared: the load average before and
after is printed beside the times, and only the ratios within one run mean much.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pantry import keys

PANTRY = str(Path(sys.executable).parent / "pantry")


def pantry(*args: str) -> float:
    """Run one `pantry` command; its wall seconds (a failure stops the benchmark with its output)."""
    start = time.perf_counter()
    result = subprocess.run([PANTRY, *args], capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        sys.exit(f"pantry {' '.join(args)} failed:\n{result.stdout[-2000:]}\n{result.stderr[-3000:]}")
    return elapsed


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graphs", type=int, default=200_000, help="states in the dataset")
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--shards", type=int, default=4)
    parser.add_argument("--block-size", type=int, default=1000, help="the unit a shard is made of")
    args = parser.parse_args()
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    size = [
        f"n_objects={args.objects}",
        f"n_graphs={args.graphs}",
        "seed=0",
        f"block_size={args.block_size}",
        "progress=false",
    ]
    ray = [
        "hydra/launcher=ray",
        f"+hydra.launcher.ray.init.num_cpus={cpus}",
        "+hydra.launcher.ray.init.include_dashboard=false",
    ]
    tmp = Path(tempfile.mkdtemp(prefix="pantry-shards-"))
    try:
        print(f"{args.graphs} states of {args.objects} objects, {cpus} CPUs; load average {load()}")
        whole = pantry("generate", *size, "workers=1", f"out={tmp}/whole")
        print(f"unsharded, one process:      {whole:8.1f} s  ({args.graphs / whole:.0f} states/s)")
        parallel = pantry("generate", *size, f"workers={cpus}", f"out={tmp}/parallel")
        print(f"unsharded, workers={cpus}:        {parallel:8.1f} s  ({args.graphs / parallel:.0f} states/s)")
        shard_list = ",".join(str(k) for k in range(args.shards))
        sharded = pantry(
            "generate",
            "-m",
            f"shard={shard_list}",
            f"num_shards={args.shards}",
            *size,
            *ray,
            f"out={tmp}/shards/${{shard}}",
        )
        folders = ",".join(str(tmp / "shards" / str(k)) for k in range(args.shards))
        merge = pantry("merge", f"shards=[{folders}]", f"out={tmp}/merged")
        print(
            f"{args.shards} shards on Ray:             {sharded:8.1f} s  (one sweep: Ray start-up included)\n"
            f"pantry merge:                {merge:8.1f} s\n"
            f"sharded on Ray + merge:      {sharded + merge:8.1f} s  "
            f"= {(sharded + merge) / whole:.2f} x one process, {(sharded + merge) / parallel:.2f} x workers={cpus}"
        )
        for name in (keys.NODES_FILE, keys.GRAPHS_FILE):
            digests = {kind: sha256(tmp / kind / name) for kind in ("whole", "parallel", "merged")}
            same = len(set(digests.values())) == 1
            size_mb = (tmp / "whole" / name).stat().st_size / 1e6
            print(
                f"{name}: {size_mb:.1f} MB, merged == unsharded == workers={cpus}: {same} ({digests['whole'][:16]})"
            )
        print(f"load average after: {load()}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
