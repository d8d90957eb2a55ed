"""Graphs per second of `pantry generate` (sampling + expert labels) on one core.

    python benchmarks/generate.py [--graphs 400] [--counts 5 15 30]

Prints one row per object count: graphs/s, episodes, mean episode length, scenes dropped.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import time  # noqa: E402

from pantry.cli.app import compose_config, to_schema  # noqa: E402
from pantry.dataset.generate import generate_tables  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--graphs", type=int, default=400, help="states generated per object count")
    parser.add_argument("--counts", type=int, nargs="+", default=[5, 15, 30])
    parser.add_argument("--strategy", default="staging", choices=["staging", "nearest_free"])
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    print(f"{'n':>4} {'graphs/s':>10} {'graphs':>7} {'episodes':>9} {'mean len':>9} {'dropped':>8}")
    for n in args.counts:
        cfg = to_schema(
            compose_config(
                "generate", [f"n_objects={n}", f"n_graphs={args.graphs}", f"expert={args.strategy}"]
            )
        )
        start = time.perf_counter()
        _, _, stats = generate_tables(cfg)
        elapsed = time.perf_counter() - start
        lengths = stats.episode_lengths
        print(
            f"{n:>4} {args.graphs / elapsed:>10.1f} {args.graphs:>7} {len(lengths):>9} "
            f"{sum(lengths) / len(lengths):>9.2f} {stats.scenes_dropped:>4}/{stats.scenes_sampled}"
        )


if __name__ == "__main__":
    main()
