"""CPU seconds of `pantry --help`, `pantry <stage> --help` and TAB completions.

    python benchmarks/cli.py [--repeats 5]

Each command runs as its own process (as the shell runs it); its CPU (user + system,
from the kernel's accounting of waited-for children) is printed, the median of the
repeats. "cold": the first call after the config changed (an empty cache folder: Hydra
composes and the snapshot is written); "warm": every later call.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PANTRY = str(Path(sys.executable).parent / "pantry")
CASES = [
    ("pantry --help", ["--help"], None),
    ("pantry train --help", ["train", "--help"], None),
    ("pantry rollout --help", ["rollout", "--help"], None),
    ("TAB: pantry tr", ["-sc", "query=bash"], "pantry tr"),
    ("TAB: pantry train model=g", ["-sc", "query=bash"], "pantry train model=g"),
    ("TAB: pantry train ep", ["-sc", "query=bash"], "pantry train ep"),
    ("TAB: pantry rollout policy=", ["-sc", "query=bash"], "pantry rollout policy="),
    ("TAB: pantry train model=mlp model.h (Hydra)", ["-sc", "query=bash"], "pantry train model=mlp model.h"),
]


def cpu_of(argv: list[str], env: dict) -> tuple[float, float]:
    """(CPU s, wall s) of one `pantry` process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([PANTRY, *argv], env=env, stdout=subprocess.DEVNULL, check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}; CPU s (median of {args.repeats}), wall s in brackets")
    print(f"{'command':<48} {'cold':>14} {'warm':>14}")
    for name, argv, line in CASES:
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "PANTRY_CACHE_DIR": cache}
            if line is not None:
                env["COMP_LINE"] = line
            cold = cpu_of(argv, env)
            warm = [cpu_of(argv, env) for _ in range(args.repeats)]
        cpu = statistics.median(c for c, _ in warm)
        wall = statistics.median(w for _, w in warm)
        print(f"{name:<48} {cold[0]:>6.2f} ({cold[1]:>5.2f}) {cpu:>6.2f} ({wall:>5.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
