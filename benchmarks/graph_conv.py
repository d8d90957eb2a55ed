"""Training-step time of pantry's GNN against the same network built from PyG's GraphConv.

    .venv/bin/python benchmarks/graph_conv.py --objects 5 15 100 --graphs 256 --repeats 30

All networks get the same weights, the same batch of complete graphs and the same
optimiser (Adam, lr 3e-3). PyG runs two ways: its scatter path (the complete-graph
edge list, `edge_index` (2, E)) and its sparse path (the transposed adjacency as a
`torch.sparse` CSR tensor, which GraphConv multiplies with `spmm`); both are built
once outside the timed loop. A repetition is a block of consecutive steps, as a
training loop runs them; blocks rotate through the networks so that drift and other
load hit all alike. The table gives median times per step, the ratios PyG / pantry
measured in the same run, and the largest absolute forward difference of each PyG
path (also relative to the largest output, since add-aggregated outputs grow with n).
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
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


def complete_adj_t(n_graphs: int, n: int) -> Tensor:
    """The transposed adjacency of `complete_edge_index` as a torch.sparse CSR tensor (N, N)."""
    edge_index = complete_edge_index(n_graphs, n)
    size = n_graphs * n
    values = torch.ones(edge_index.shape[1])
    # adj_t[i, j] = 1 for an edge j -> i: rows are targets, what PyG's spmm path reads
    coo = torch.sparse_coo_tensor(edge_index.flip(0), values, (size, size)).coalesce()
    with warnings.catch_warnings():  # "sparse CSR support is in beta": known, and what PyG uses
        warnings.simplefilter("ignore", UserWarning)
        return coo.to_sparse_csr()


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

    adj_t = complete_adj_t(args.graphs, n)  # (N, N) sparse CSR

    ours = GNN(args.features, args.hidden, args.layers, N_CLASSES, args.aggr)
    scatter = PygGNN(args.features, args.hidden, args.layers, N_CLASSES, args.aggr)
    sparse = PygGNN(args.features, args.hidden, args.layers, N_CLASSES, args.aggr)
    scatter.load_state_dict(ours.state_dict(), strict=True)
    sparse.load_state_dict(ours.state_dict(), strict=True)
    with torch.no_grad():
        mine = ours(x, batch, args.graphs)
        reference = scatter(x, edge_index)  # (N, C)
        diff = max_abs_diff(mine, reference)
        diff_sparse = max_abs_diff(mine, sparse(x, adj_t))
        scale = float(reference.abs().max())

    adam = {"default": {}, "foreach": {"foreach": True}, "fused": {"fused": True}}[args.adam]
    networks = {  # name -> (network, its inputs after x)
        "ours": (ours, (x, batch, args.graphs)),
        "scatter": (scatter, (x, edge_index)),
        "sparse": (sparse, (x, adj_t)),
    }

    def stepper(network: nn.Module, inputs: tuple) -> Callable[[], None]:
        optimiser = torch.optim.Adam(network.parameters(), lr=3e-3, **adam)
        return lambda: train_step(network, optimiser, y, *inputs)

    steps = {name: stepper(network, inputs) for name, (network, inputs) in networks.items()}
    for _ in range(args.warmup):
        for step in steps.values():
            step()
    times: dict[str, list[float]] = {name: [] for name in steps}
    for _ in range(args.repeats):
        for name, step in steps.items():
            times[name].append(timed(step, args.block))
    ms = {name: statistics.median(t) * 1e3 for name, t in times.items()}
    return {
        "n": n,
        "edges": edge_index.shape[1],
        "pyg_ms": ms["scatter"],
        "sparse_ms": ms["sparse"],
        "ours_ms": ms["ours"],
        "ratio": ms["scatter"] / ms["ours"],
        "sparse_ratio": ms["sparse"] / ms["ours"],
        "diff": diff,
        "rel": diff / scale,
        "sparse_rel": diff_sparse / scale,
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
    header = f"{'n':>5} {'edges':>9} {'pantry ms':>10} {'scatter ms':>11} {'sparse ms':>10} "
    print(
        header + f"{'scatter/pantry':>15} {'sparse/pantry':>14} {'target':>7} {'rel diff':>9} {'sparse':>8}"
    )
    summary = []
    for n in args.objects:
        r = bench(n, args)
        target = f"{TARGETS[n]:.0f}x" if n in TARGETS else "-"
        print(
            f"{r['n']:>5} {r['edges']:>9} {r['ours_ms']:>10.3f} {r['pyg_ms']:>11.3f} {r['sparse_ms']:>10.3f} "
            f"{r['ratio']:>14.1f}x {r['sparse_ratio']:>13.1f}x {target:>7} {r['rel']:>9.1e} {r['sparse_rel']:>8.1e}"
        )
        summary.append(f"n={n}: scatter {r['ratio']:.1f}x, sparse {r['sparse_ratio']:.1f}x")
    print("PyG / pantry per training step: " + "; ".join(summary))


if __name__ == "__main__":
    main()
