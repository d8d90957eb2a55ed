"""One paper GNN run of `pantry train` against its floor, and ten seeds in one stack against one.

    python benchmarks/train.py [--epochs 100] [--graphs 1000] [--seeds 10] [--repeats 3]

The floor is the smallest loop that does the same work: the same network, data,
split and batch order, torch's Adam, the test split scored every epoch and
train/val every 10 epochs (what the paper's figures and metrics.json need), the
weights and the metric rows written once at the end. pantry adds run-state
checks, checkpoints every 10 epochs, metrics.parquet, config.yaml and metrics.json.
Repetitions alternate between the two so that other load hits both alike; the
table gives median wall and CPU seconds (CPU time is the steadier figure on a
shared machine) and the ratios measured in this run.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import dataclasses  # noqa: E402
import io  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import pyarrow as pa  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

from pantry.cli.app import compose_config, to_schema  # noqa: E402
from pantry.dataset import write_dataset  # noqa: E402
from pantry.dataset.tensors import load_dataset  # noqa: E402
from pantry.model import GNN  # noqa: E402
from pantry.train.loop import train  # noqa: E402
from pantry.train.metrics import summarise  # noqa: E402
from pantry.train.split import split_indices  # noqa: E402

SCORE_EVERY = 10

try:  # one stack for many seeds; an older pantry trains them one after another
    from pantry.train.loop import train_many
except ImportError:  # pragma: no cover

    def train_many(cfgs: list) -> list[dict]:
        return [train(c) for c in cfgs]


def floor(data: Path, out: Path, seed: int, epochs: int, batch_size: int = 32, lr: float = 3e-3) -> None:
    """The minimal standalone loop (dense (G, n, F) tensors, no checkpoints)."""
    dataset = load_dataset(data)
    splits = split_indices(dataset, "graph", 0.7, 0.2, seed)
    n = int(dataset.n_objects[0])
    x = torch.cat([dataset.pos, dataset.goal], dim=1).reshape(dataset.n_graphs, n, 6)
    y = dataset.y.reshape(dataset.n_graphs, n)
    parts = {s: (x[i].reshape(-1, 6), y[i].reshape(-1), len(i)) for s, i in splits.items()}
    batch_of = {g: torch.arange(g).repeat_interleave(n) for g in {len(i) for i in splits.values()}}
    train_x, train_y = x[splits["train"]], y[splits["train"]]
    torch.manual_seed(seed)
    model = GNN()
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    order_gen = torch.Generator().manual_seed(seed)
    rows = []
    for epoch in range(epochs + 1):
        if epoch:
            model.train()
            order = torch.randperm(len(train_x), generator=order_gen)
            for start in range(0, len(order), batch_size):
                idx = order[start : start + batch_size]
                g = len(idx)
                batch = batch_of.get(g)
                if batch is None:
                    batch = batch_of[g] = torch.arange(g).repeat_interleave(n)
                logits = model(train_x[idx].reshape(-1, 6), batch, g)
                loss = F.cross_entropy(logits, train_y[idx].reshape(-1))
                optimiser.zero_grad(set_to_none=True)
                loss.backward()
                optimiser.step()
        model.eval()
        with torch.no_grad():
            for split, (px, py, g) in parts.items():
                if split == "test" or epoch % SCORE_EVERY == 0 or epoch == epochs:
                    rows.append({"epoch": epoch, "split": split, **summarise(model(px, batch_of[g], g), py)})
    out.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    torch.save(model.state_dict(), buffer)
    (out / "weights.pt").write_bytes(buffer.getvalue())
    pq.write_table(pa.Table.from_pylist(rows), out / "metrics.parquet")


def timed(prepare: Callable[[int], Callable[[], object]], r: int) -> tuple[float, float]:
    """(wall s, CPU s) of repetition r of a case; `prepare(r)` (configs, not timed) gives the work."""
    work = prepare(r)
    wall, cpu = time.perf_counter(), time.process_time()
    work()
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--epochs", type=int, default=100)
    parser.add_argument("--graphs", type=int, default=1000)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--fused", action="store_true", help="also time fused=true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    root = Path(tempfile.mkdtemp(prefix="pantry-bench-train-"))
    try:
        data = root / "data"
        write_dataset(data, to_schema(compose_config("generate", [f"n_graphs={args.graphs}", "seed=0"])))

        # split=graph: the paper's split, the floor's, and one split size for every seed (an
        # older pantry, without the option, always split so)
        common = [f"data={data}", f"epochs={args.epochs}", "progress=false", "out=unused"]
        try:
            template = to_schema(compose_config("train", [*common, "split=graph"]))
        except Exception:  # pragma: no cover - the "before" column's pantry
            template = to_schema(compose_config("train", common))

        def cfg(seed: int, tag: str, **extra):
            # composed once above: Hydra's composition (~0.3 s a config) is not training time
            return dataclasses.replace(template, seed=seed, out=str(root / tag / f"s{seed}"), **extra)

        def pantry(tag: str, seeds: int, **extra) -> Callable[[int], Callable[[], object]]:
            def prepare(r: int) -> Callable[[], object]:
                configs = [cfg(s, f"{tag}{r}", **extra) for s in range(seeds)]
                return lambda: train_many(configs)

            return prepare

        cases: dict[str, Callable[[int], Callable[[], object]]] = {
            "floor": lambda r: lambda: floor(data, root / f"floor{r}", 0, args.epochs),
            "pantry": pantry("one", 1),
            f"pantry {args.seeds} seeds": pantry("many", args.seeds),
        }
        if args.fused:
            cases["pantry fused"] = pantry("fused", 1, fused=True)
            cases[f"pantry {args.seeds} seeds fused"] = pantry("manyf", args.seeds, fused=True)
        cases["floor"](-1)()  # warm-up: imports, allocator, first-call costs
        train_many([cfg(0, "warm", epochs=1)])
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in cases}
        for r in range(args.repeats):
            for name, work in cases.items():
                times[name].append(timed(work, r))
        med = {
            name: (statistics.median(w for w, _ in t), statistics.median(c for _, c in t))
            for name, t in times.items()
        }
        print(
            f"paper GNN, {args.graphs} graphs of 5 objects, {args.epochs} epochs, one core, median of {args.repeats}"
        )
        print(f"| {'case':<22} | {'wall s':>7} | {'cpu s':>7} | {'/ floor (cpu)':>13} |")
        print(f"|{'-' * 24}|{'-' * 9}|{'-' * 9}|{'-' * 15}|")
        for name, (wall, cpu) in med.items():
            print(f"| {name:<22} | {wall:>7.2f} | {cpu:>7.2f} | {cpu / med['floor'][1]:>13.2f} |")
        one, many = med["pantry"][1], med[f"pantry {args.seeds} seeds"][1]
        print(f"pantry / floor: {med['pantry'][1] / med['floor'][1]:.2f} (goal <= 1.15)")
        print(f"{args.seeds} seeds / 1 seed: {many / one:.2f} (goal <= 3)")
        if args.fused:
            fused_many = med[f"pantry {args.seeds} seeds fused"][1]
            print(f"{args.seeds} seeds fused / 1 seed fused: {fused_many / med['pantry fused'][1]:.2f}")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
