"""A training epoch of the geometric pairwise model against the paper GNN's, as n grows.

    python benchmarks/pairwise.py [--counts 5 15 30 50 100] [--graphs 300] [--epochs 2] [--repeats 2]

For each object count: one dataset of `--graphs` states (world=table_large, whose
table grows with n beyond 10 objects, so each object has about as many neighbours at
100 objects as at 15), then `pantry train` of model=gnn and model=geometric on it, one
seed each, alternating (`--repeats` times: the best of each counts, so that load from
elsewhere hits both alike), on one thread. The figure is the mean wall time of a
training pass (`train_many`'s seconds_per_epoch: forward, backward and Adam over the
train split; no scoring). Printed: geometric / GNN per count, and the exponents of
least-squares fits of log(epoch seconds) on log(n) from n = 15 on.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pantry.cli.app import compose_config, to_schema  # noqa: E402
from pantry.dataset import write_dataset  # noqa: E402
from pantry.train.loop import train_many  # noqa: E402

FIT_FROM = 15
MODELS = ("gnn", "geometric")


def epoch_seconds(data: Path, out: Path, model: str, epochs: int) -> float:
    cfg = to_schema(
        compose_config(
            "train",
            [
                f"data={data}",
                f"out={out}",
                f"model={model}",
                f"epochs={epochs}",
                "progress=false",
                "threads=1",
            ],
        )
    )
    seconds: dict[str, float] = {}
    train_many([cfg], seconds_per_epoch=seconds)
    return next(iter(seconds.values()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[5, 15, 30, 50, 100])
    parser.add_argument("--graphs", type=int, default=300)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    best: dict[tuple[str, int], float] = {}
    print(f"{'n':>4} {'gnn s/epoch':>12} {'geometric s/epoch':>18} {'geometric/gnn':>14}")
    with tempfile.TemporaryDirectory(prefix="pantry-pairwise-") as tmp:
        for n in args.counts:
            data = Path(tmp) / f"n{n}"
            overrides = ["world=table_large", f"n_objects={n}", f"n_graphs={args.graphs}", "progress=false"]
            write_dataset(data, to_schema(compose_config("generate", [*overrides, f"out={data}"])))
            for rep in range(args.repeats):
                for model in MODELS:
                    out = Path(tmp) / f"run_{model}_{n}_{rep}"
                    seconds = epoch_seconds(data, out, model, args.epochs)
                    best[model, n] = min(best.get((model, n), float("inf")), seconds)
            gnn, geo = best["gnn", n], best["geometric", n]
            print(f"{n:>4} {gnn:>12.4f} {geo:>18.4f} {geo / gnn:>13.2f}x")
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg())
    ratios = ", ".join(f"{best['geometric', n] / best['gnn', n]:.1f}x at n={n}" for n in args.counts)
    print(f"geometric / gnn epoch: {ratios} (goal <= 3 at n=5); load average {load}")
    fitted = [n for n in args.counts if n >= FIT_FROM]
    if len(fitted) >= 2:
        slopes = {
            model: np.polyfit(np.log(fitted), np.log([best[model, n] for n in fitted]), 1)[0]
            for model in MODELS
        }
        print(
            f"epoch grows as n^{slopes['geometric']:.2f} for geometric (goal <= 1.2), "
            f"n^{slopes['gnn']:.2f} for gnn, from n={min(fitted)} to n={max(fitted)} at {args.graphs} states"
        )


if __name__ == "__main__":
    main()
