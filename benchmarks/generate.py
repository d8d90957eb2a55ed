"""Graphs per second of `pantry generate` against the loop-per-object reference generator.

    python benchmarks/generate.py                  # n = 5 ... 100 on one core, then 100k states on two
    python benchmarks/generate.py --counts 5 --no-large

Both generators follow the same rules (DESIGN.md sections 2-3) on the same table,
`world=table_large` (the paper's table up to 10 objects, then growing with n so
that 100 objects fit); the reference (tests/reference/generator.py) is plain
Python, one object at a time. Each row times both in the same run on one core
(CPU seconds, best of --repeat, interleaved) and prints pantry / reference and
pantry's milliseconds per state; then the exponent of a least-squares fit of
log(ms per state) on log(n) from n = 15 on. pantry's counts hold whole episodes
(about 1.5 n states each, at least ten at n = 100); the reference's at large n hold
a few states of one episode (a whole one takes minutes), so it is charged its
scene's sampling over those few states: the ratios there lean its way less than
they look. The last line times 100k states at n = 5 with worker processes on
every core: wall time, and the CPU seconds of all processes (on a busy machine
the wall time says more about the neighbours).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import inspect  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

# pantry first, from wherever PYTHONPATH or the install puts it (run_all.py --before points
# PYTHONPATH at an older checkout); then the reference generator, always this checkout's.
from pantry.cli.app import compose_config, to_schema  # noqa: E402
from pantry.dataset.generate import generate_tables  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.reference.generator import RefWorld  # noqa: E402
from tests.reference.generator import generate as reference_generate  # noqa: E402
from tests.reference.world import RefTable  # noqa: E402

sys.path.pop(0)

# States per object count: enough for a steady rate (ten episodes and more), small enough for `make bench`.
GRAPHS = {5: 4000, 15: 1500, 30: 1500, 50: 1500, 100: 1500}
REFERENCE_GRAPHS = {5: 1000, 15: 150, 30: 30, 50: 10, 100: 2}  # the reference is slow at large n
MAX_DROP = 0.5
FIT_FROM = 15  # the exponent is fitted from here on: below, the table does not grow with n


def config(n: int, graphs: int, strategy: str, extra: list[str] = ()):
    overrides = ["world=table_large", f"n_objects={n}", f"n_graphs={graphs}", f"expert={strategy}"]
    overrides.append("progress=false")
    # Dense scenes (n = 50) drop some scenes for want of a parking pose; both sides tolerate it.
    overrides += [f"max_drop_fraction={MAX_DROP}", *extra]
    return to_schema(compose_config("generate", overrides))


def seconds(fn, *args, **kwargs) -> float:
    """CPU seconds of one call: both sides run in this process, and CPU time barely moves on a busy machine."""
    start = time.process_time()
    fn(*args, **kwargs)
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=list(GRAPHS))
    parser.add_argument("--scale", type=float, default=1.0, help="multiply the states per count")
    parser.add_argument("--repeat", type=int, default=3, help="timings per side; the best counts")
    parser.add_argument("--strategy", default="staging", choices=["staging", "nearest_free"])
    parser.add_argument("--large", type=int, default=100_000, help="states at n = 5 on every core (0: skip)")
    parser.add_argument("--no-large", dest="large", action="store_const", const=0)
    args = parser.parse_args()
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if cores:
        os.sched_setaffinity(0, {cores[0]})  # one core for the side-by-side rows
    generate_tables(config(5, 20, args.strategy))  # warm-up: first-call costs are no rate
    reference_generate(5, 20, 0, strategy=args.strategy, max_drop_fraction=MAX_DROP)
    print(
        f"{'n':>4} {'graphs':>7} {'pantry/s':>10} {'ms/state':>9} {'graphs':>7} {'reference/s':>12} "
        f"{'ratio':>7}"
    )
    ratios: dict[int, float] = {}
    per_state: dict[int, float] = {}
    for n in args.counts:
        graphs = max(20, int(GRAPHS.get(n, 300) * args.scale))
        cfg = config(n, graphs, args.strategy)
        ref_graphs = max(2, int(REFERENCE_GRAPHS.get(n, 60) * args.scale))
        world = cfg.world.sized_for(n)
        ref_world = RefWorld(
            table=RefTable(world.width, world.depth, world.staging_depth, world.gripper_clearance)
        )
        ours, theirs = float("inf"), float("inf")
        for k in range(args.repeat):  # interleaved, best of each
            ours = min(ours, seconds(generate_tables, cfg))
            if k == 0 or n < 30:  # one whole reference episode at n >= 30 takes many seconds
                theirs = min(
                    theirs,
                    seconds(
                        reference_generate,
                        n,
                        ref_graphs,
                        0,
                        world=ref_world,
                        strategy=args.strategy,
                        max_drop_fraction=MAX_DROP,
                    ),
                )
        per_state[n] = 1000 * ours / graphs
        ours, theirs = graphs / ours, ref_graphs / theirs
        print(
            f"{n:>4} {graphs:>7} {ours:>10.0f} {per_state[n]:>9.3f} {ref_graphs:>7} {theirs:>12.1f} "
            f"{ours / theirs:>6.1f}x"
        )
        ratios[n] = ours / theirs
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    if ratios:
        shown = ", ".join(f"{r:.1f}x at n={n}" for n, r in ratios.items())
        print(f"generation, pantry / reference: {shown} (goal >= 10 at every n); load average {load}")
    fitted = [n for n in per_state if n >= FIT_FROM]
    if len(fitted) >= 2:
        slope = np.polyfit(np.log(fitted), np.log([per_state[n] for n in fitted]), 1)[0]
        largest = max(per_state)
        print(
            f"generation cost per state grows as n^{slope:.2f} from n={min(fitted)} to n={max(fitted)} "
            f"(goal <= 1.5); {per_state[largest]:.2f} ms per state at n={largest} on one core "
            f"(goal <= 10 ms at n=100)"
        )
    if args.large:
        if cores:
            os.sched_setaffinity(0, set(cores))
        workers = max(1, len(cores) or os.cpu_count() or 1)
        kwargs = {"workers": workers} if "workers" in inspect.signature(generate_tables).parameters else {}
        if not kwargs:
            workers = 1  # a generator without worker processes
        cfg = config(5, args.large, args.strategy)
        before = os.times()
        start = time.perf_counter()
        generate_tables(cfg, **kwargs)
        elapsed = time.perf_counter() - start
        after = os.times()
        # CPU seconds of this process and its workers: what the work costs however busy the machine is
        cpu = sum(after[:4]) - sum(before[:4])
        load = " / ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
        print(
            f"{args.large} states at n=5 on {workers} worker(s): {elapsed:.1f} s wall "
            f"({args.large / elapsed:.0f}/s), {cpu:.1f} CPU s, load average {load} "
            f"(goal: 100000 in <= 10 s, i.e. {args.large} in <= {args.large / 1e4:.1f} s)"
        )


if __name__ == "__main__":
    main()
