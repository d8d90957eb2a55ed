"""Training-step time of pantry's GNN against the same network built from PyG's GraphConv.

    .venv/bin/python benchmarks/graph_conv.py --objects 5 15 100 --graphs 256 --repeats 30

Both networks get the same weights, the same batch of complete graphs and the same
optimiser (Adam, lr 3e-3); PyG gets the complete-graph edge list, built once outside
the timed loop. A repetition is a block of consecutive steps, as a training loop runs
them; blocks alternate between the two networks so that drift and other load hit both
alike. The table gives median times per step, the ratio PyG / pantry measured in the
same run, and the largest absolute forward difference (also relative to the largest
output, since the add-aggregated outputs grow with n).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch
import torch_geometric.nn as pyg_nn
from torch import Tensor, nn

from pantry.keys import N_CLASSES
from pantry.model import GNN

TARGETS = {5: 2.0, 15: 4.0, 100: 40.0}  # the speed-ups pantry's GNN is meant to reach


class PygGNN(nn.Module):
    """pantry's GNN layer for layer, with PyG's GraphConv; state dicts are interchangeable."""

    def __init__(self, in_features: int, hidden: int, layers: int, n_classes: int, aggr: str):
        super().__init__()
        widths = [in_features] + [hidden] * layers
        self.convs = nn.ModuleList(
            pyg_nn.GraphConv(a, b, aggr=aggr) for a, b in zip(widths[:-1], widths[1:], strict=True)
        )
        self.head = nn.Linear(hidden, n_classes)

    def forward(self, x: Tensor, edge_index: Tensor) -> Tensor:
        h = x  # (N, F)
        for conv in self.convs:
            h = conv(h, edge_index).relu_()  # (N, hidden)
        return self.head(h)  # (N, C)


def complete_edge_index(n_graphs: int, n: int) -> Tensor:
    """(2, G n (n - 1)) edges j -> i between all distinct nodes of each graph."""
    local = torch.ones(n, n, dtype=torch.bool).fill_diagonal_(False).nonzero().t()  # (2, n(n-1))
    offsets = torch.arange(n_graphs).repeat_interleave(local.shape[1]) * n  # (E,)
    return local.repeat(1, n_graphs) + offsets  # (2, E)


def train_step(model: nn.Module, optimiser: torch.optim.Optimizer, y: Tensor, *inputs) -> None:
    optimiser.zero_grad(set_to_none=True)
    loss = nn.functional.cross_entropy(model(*inputs), y)
    loss.backward()
    optimiser.step()


def timed(step: Callable[[], None], steps: int) -> float:
    """Seconds per step over ``steps`` consecutive steps, as a training loop runs them."""
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return (time.perf_counter() - start) / steps


def max_abs_diff(a: Tensor, b: Tensor) -> float:
    """Largest elementwise |a - b|, the figure reported next to assert_close."""
    return float((a - b).abs().max())


def bench(n: int, args: argparse.Namespace) -> dict[str, float]:
    g = torch.Generator().manual_seed(n)
    n_nodes = args.graphs * n
    x = torch.rand(n_nodes, args.features, generator=g)  # (N, F)
    y = torch.randint(0, N_CLASSES, (n_nodes,), generator=g)  # (N,)
    batch = torch.arange(args.graphs).repeat_interleave(n)  # (N,)
    edge_index = complete_edge_index(args.graphs, n)  # (2, E)

    ours = GNN(args.features, args.hidden, args.layers, N_CLASSES, args.aggr)
    theirs = PygGNN(args.features, args.hidden, args.layers, N_CLASSES, args.aggr)
    theirs.load_state_dict(ours.state_dict(), strict=True)
    with torch.no_grad():
        reference = theirs(x, edge_index)  # (N, C)
        diff = max_abs_diff(ours(x, batch, args.graphs), reference)
        scale = float(reference.abs().max())

    adam = {"default": {}, "foreach": {"foreach": True}, "fused": {"fused": True}}[args.adam]
    opt_ours = torch.optim.Adam(ours.parameters(), lr=3e-3, **adam)
    opt_theirs = torch.optim.Adam(theirs.parameters(), lr=3e-3, **adam)

    def step_ours() -> None:
        train_step(ours, opt_ours, y, x, batch, args.graphs)

    def step_theirs() -> None:
        train_step(theirs, opt_theirs, y, x, edge_index)

    for _ in range(args.warmup):
        step_ours()
        step_theirs()
    t_ours, t_theirs = [], []
    for _ in range(args.repeats):
        t_ours.append(timed(step_ours, args.block))
        t_theirs.append(timed(step_theirs, args.block))
    ms_ours = statistics.median(t_ours) * 1e3
    ms_theirs = statistics.median(t_theirs) * 1e3
    return {
        "n": n,
        "edges": edge_index.shape[1],
        "pyg_ms": ms_theirs,
        "ours_ms": ms_ours,
        "ratio": ms_theirs / ms_ours,
        "diff": diff,
        "rel": diff / scale,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, nargs="+", default=[5, 15, 100])
    parser.add_argument("--graphs", type=int, default=256)
    parser.add_argument("--features", type=int, default=6)
    parser.add_argument("--hidden", type=int, default=50)
    parser.add_argument("--layers", type=int, default=2)
    parser.add_argument("--aggr", choices=["add", "mean"], default="add")
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--block", type=int, default=5, help="consecutive steps per repeat")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--adam",
        choices=["default", "foreach", "fused"],
        default="default",
        help="Adam implementation, the same for both networks",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    print(
        f"train step (forward + cross-entropy + backward + Adam), {args.graphs} complete graphs, "
        f"aggr={args.aggr}, Adam {args.adam}, {args.threads} thread(s), "
        f"median of {args.repeats} x {args.block} steps, torch {torch.__version__}"
    )
    header = f"{'n':>5} {'edges':>10} {'pyg ms':>10} {'pantry ms':>10} {'pyg/pantry':>11} "
    print(header + f"{'target':>7} {'max |diff|':>11} {'/ max |y|':>10}")
    for n in args.objects:
        r = bench(n, args)
        target = f"{TARGETS[n]:.0f}x" if n in TARGETS else "-"
        print(
            f"{r['n']:>5} {r['edges']:>10} {r['pyg_ms']:>10.3f} {r['ours_ms']:>10.3f} "
            f"{r['ratio']:>10.1f}x {target:>7} {r['diff']:>11.2e} {r['rel']:>10.1e}"
        )


if __name__ == "__main__":
    main()
