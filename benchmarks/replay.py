"""Size and CPU cost of `pantry replay LOG --save X.rrd` against the MCAP it replays.

    python benchmarks/replay.py [--work DIR] [--episodes 100] [--objects 15] [--repeats 3]

Builds (once, in DIR) a rollout log as a user gets one: a gnn trained for 5 epochs on
300 states of 5 objects, rolled out with policy=masked on `--episodes` scenes of
`--objects` objects (the model's probabilities in every step). Then replays it to an
.rrd `--repeats` times in fresh processes and prints the .rrd's size over the MCAP's
and the CPU seconds of the whole `pantry replay` process (all its threads: Rerun
encodes and writes in its own), with the wall time beside them.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

PANTRY = str(Path(sys.executable).parent / "pantry")


def pantry(*args: str) -> None:
    subprocess.run([PANTRY, *args, "progress=false"], check=True, stdout=subprocess.DEVNULL)


def build_log(work: Path, episodes: int, objects: int) -> Path:
    log = work / "gnn" / "rollout" / "rollouts.mcap"
    if not log.is_file():
        pantry("generate", "n_objects=5", "n_graphs=300", "seed=0", f"out={work}/ds")
        pantry("train", "model=gnn", f"data={work}/ds", "epochs=5", f"out={work}/gnn")
        pantry(
            "rollout", f"run={work}/gnn", "policy=masked", f"n_objects={objects}", f"episodes={episodes}",
            f"out={work}/gnn/rollout", "log_start=2026-01-01T00:00:00",
        )  # fmt: skip
    return log


def replay_cpu(log: Path, rrd: Path) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([PANTRY, "replay", str(log), "--save", str(rrd)], check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime, wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("benchmarks/.work/replay"))
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--objects", type=int, default=15)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    log = build_log(args.work.resolve(), args.episodes, args.objects)
    rrd = args.work / "episodes.rrd"
    runs = [replay_cpu(log, rrd) for _ in range(args.repeats)]
    mcap_mb, rrd_mb = log.stat().st_size / 1e6, rrd.stat().st_size / 1e6
    cpu = statistics.median(c for c, _ in runs)
    wall = statistics.median(w for _, w in runs)
    print(
        f"load average {os.getloadavg()[0]:.1f}; {args.episodes} episodes of {args.objects} objects (masked gnn)"
    )
    print(f"MCAP {mcap_mb:.2f} MB, .rrd {rrd_mb:.2f} MB: {rrd_mb / mcap_mb:.1f}x   goal <= 5x")
    print(
        f"pantry replay --save: {cpu:.2f} CPU s, {wall:.2f} s wall (median of {args.repeats})   goal <= 5 CPU s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
