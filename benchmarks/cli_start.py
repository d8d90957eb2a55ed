"""What a `pantry` call costs the tests cold (the installed script) and warm (tests/warm.py).

    python benchmarks/cli_start.py [--calls 5]

The command-line tests run `pantry` dozens of times; each cold start imports Hydra,
torch and pyarrow again. tests/warm.py loads the entry point once and forks a process
per call. This times the same calls both ways, interleaved, in one run: wall seconds
per call (what a test waits for), best and median, and the cold / warm ratio, with
the load average (on a busy machine the cold start suffers most: it reads and
compiles the most).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tests.warm import WARM  # noqa: E402

sys.path.pop(0)

PANTRY = str(Path(sys.executable).parent / "pantry")
CALLS = {  # what the tests run most: a stage's help, a config check, a small generate
    "generate --help": ["generate", "--help"],
    "train --cfg job": ["train", "model=mlp", "seed=7", "--cfg", "job", "--resolve"],
    "generate 20 states": ["generate", "n_graphs=20", "progress=false"],  # a new out each call
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5, help="calls of each kind, each way")
    args = parser.parse_args()
    out = Path(os.environ.get("TMPDIR", "/tmp")) / f"pantry-cli-start-{os.getpid()}"
    start = time.perf_counter()
    WARM.run("--version")  # the server's own start-up, once per test process
    server = time.perf_counter() - start
    print(f"warm server start-up (once per test process): {server:.2f} s")
    print(f"{'call':<20} {'cold best':>9} {'cold med':>9} {'warm best':>9} {'warm med':>9} {'cold/warm':>9}")
    ratios = []
    for name, argv in CALLS.items():
        cold, warm = [], []
        for k in range(args.calls):  # interleaved: the machine's load hits both alike
            writes = argv[0] == "generate" and "--help" not in argv
            t = time.perf_counter()
            extra = [f"out={out}/{name[:3]}_cold{k}"] if writes else []
            done = subprocess.run([PANTRY, *argv, *extra], cwd=ROOT, capture_output=True, text=True)
            cold.append(time.perf_counter() - t)
            assert done.returncode == 0, done.stderr
            extra = [f"out={out}/{name[:3]}_warm{k}"] if writes else []
            t = time.perf_counter()
            again = WARM.run(*argv, *extra, cwd=ROOT)
            warm.append(time.perf_counter() - t)
            assert again.returncode == 0, again.stderr
            if not writes:
                assert again.stdout == done.stdout
        ratio = statistics.median(cold) / statistics.median(warm)
        ratios.append(ratio)
        print(
            f"{name:<20} {min(cold):>9.2f} {statistics.median(cold):>9.2f} {min(warm):>9.2f} "
            f"{statistics.median(warm):>9.2f} {ratio:>8.1f}x"
        )
    shutil.rmtree(out, ignore_errors=True)
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg())
    print(
        f"cli call, cold / warm (median wall): {', '.join(f'{r:.1f}x' for r in ratios)}; "
        f"load average {load} (goal: the suite's CLI tests share one warm start)"
    )


if __name__ == "__main__":
    main()
