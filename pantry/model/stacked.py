"""The paper's networks over a stack of seeds: weights (S, ...), inputs (S, N, F), one kernel per layer.

Mirrors `GNN.forward_dense` (see GraphConv.forward_dense for the algebra) and
`MLP.forward` with batched matmuls over the seed axis. `torch.func.vmap` does
the same for any network, but at this size its per-op batching costs three
times the network itself; pantry/train/stack.py uses these where they exist
and vmap elsewhere. Each seed's slice of `bmm`/`baddbmm` is computed from that
slice alone, so a seed's numbers do not depend on the stack it is in.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from pantry.model.graph_conv import equal_graph_size

Params = dict[str, Tensor]


def _linear(x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
    """x (S, M, F) times weight (S, O, F)^T plus bias (S, O) -> (S, M, O)."""
    if bias is None:
        return torch.bmm(x, weight.transpose(1, 2))
    return torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))


def gnn(
    params: Params, x: Tensor, batch: Tensor, n_graphs: int, prefix: str = "", aggr: str = "add"
) -> Tensor:
    """Logits (S, N, C) of stacked GNNs on graphs of n nodes each (`batch` shared by the seeds)."""
    s, n_nodes, _ = x.shape
    n = equal_graph_size(batch, n_graphs)
    if n is None:
        raise ValueError("stacked forward needs graphs of one size")
    scale = 1.0 if aggr == "add" else 1.0 / max(n - 1, 1)
    h = x.view(s, n_graphs, n, -1)  # (S, G, n, F)
    layer = 0
    while f"{prefix}convs.{layer}.lin_rel.weight" in params:
        conv = f"{prefix}convs.{layer}."
        w_rel, w_root = params[conv + "lin_rel.weight"], params[conv + "lin_root.weight"]  # (S, O, F)
        bias = params.get(conv + "lin_rel.bias")  # (S, O)
        w_self = torch.sub(w_root, w_rel, alpha=scale)  # (S, O, F)
        w_graph = w_rel if scale == 1.0 else w_rel * scale
        graph_term = _linear(h.sum(dim=2), w_graph, bias)  # (S, G, O)
        node_term = _linear(h.reshape(s, n_nodes, -1), w_self, None).view(s, n_graphs, n, -1)
        h = (node_term + graph_term.unsqueeze(2)).relu_()  # (S, G, n, O)
        layer += 1
    out = _linear(h.reshape(s, n_nodes, -1), params[prefix + "head.weight"], params[prefix + "head.bias"])
    return out  # (S, N, C)


def baseline(params: Params, x: Tensor, batch: Tensor, n_graphs: int, aggr: str = "add") -> Tensor:
    return gnn(params, torch.zeros_like(x), batch, n_graphs, prefix="gnn.", aggr=aggr)


def mlp(params: Params, x: Tensor, batch: Tensor, n_graphs: int, n_objects: int) -> Tensor:
    s, n_nodes, _ = x.shape
    h = x.reshape(s, n_graphs, -1)  # (S, G, n F)
    layers = sorted({int(k.split(".")[1]) for k in params if k.startswith("net.")})
    for i, layer in enumerate(layers):
        h = _linear(h, params[f"net.{layer}.weight"], params[f"net.{layer}.bias"])
        if i < len(layers) - 1:
            h = h.relu_()
    return h.reshape(s, n_nodes, -1)  # (S, N, C)


def stacked_forward(model: torch.nn.Module) -> Callable[[Params, Tensor, Tensor, int], Tensor] | None:
    """The stacked forward for `model`'s kind, or None where only vmap applies."""
    from pantry.model import GNN, MLP, Baseline

    if type(model) is GNN:
        aggr = model.convs[0].aggr
        return lambda p, x, b, g: gnn(p, x, b, g, aggr=aggr)
    if type(model) is Baseline:
        aggr = model.gnn.convs[0].aggr
        return lambda p, x, b, g: baseline(p, x, b, g, aggr=aggr)
    if type(model) is MLP:
        return lambda p, x, b, g: mlp(p, x, b, g, model.n_objects)
    return None
