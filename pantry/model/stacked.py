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


ALIGN = 16  # floats: 64 bytes, the alignment of torch's CPU allocations


def _aligned(x: Tensor) -> Tensor:
    """`x` (S, M, F), or a copy of it laid out so that every seed's (M, F) block starts on a
    64-byte boundary, as a tensor of its own would.

    The CPU matmul of the paper's 3-class head rounds differently when its input does
    not start on a 16-byte boundary (torch 2.13 on this AMD EPYC: any offset that is not
    a multiple of 4 floats). A stack's seed k starts k * M * F floats in, so with M * F
    not a multiple of 16 (a last, partial batch: 9 graphs of 5 objects) a seed's numbers
    would depend on its place in the stack. The copy is padded between the blocks.
    """
    s, m, f = x.shape
    step, row, col = x.stride()
    blocks = col == 1 and (row == f or m == 1)  # each seed's (M, F) block is contiguous
    if blocks and (s == 1 or step % ALIGN == 0) and x.data_ptr() % (4 * ALIGN) == 0:
        return x
    size = m * f
    padded = -(-size // ALIGN) * ALIGN
    return torch.nn.functional.pad(x.reshape(s, size), (0, padded - size))[:, :size].view(s, m, f)


class _Linear(torch.autograd.Function):
    """bmm(x, weight^T) (+ bias) whose weight gradient is grad^T x, the product torch's
    `F.linear` backward takes. bmm's own backward takes x^T grad and transposes it: the
    same numbers in exact arithmetic, but another matmul shape, which for a layer with
    more outputs than inputs (the paper's first GraphConv: 6 -> 50) rounds differently, so
    a stacked seed would drift from a plain model. Where a layer has as many outputs or
    fewer (the 3-class head) it is bmm's x^T grad that equals the plain model's, and that
    grad^T x of a stack of several seeds would not (measured with torch 2.13 on this
    machine; tests/train/test_stack.py compares with torch's own loop), so only the
    widening layers take this path (`_linear`)."""

    @staticmethod
    def forward(ctx, x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:  # type: ignore[override]
        ctx.save_for_backward(x, weight)
        ctx.has_bias = bias is not None
        if bias is None:
            return torch.bmm(x, weight.transpose(1, 2))
        return torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor | None, Tensor | None, Tensor | None]:  # type: ignore[override]
        x, weight = ctx.saved_tensors
        grad_x = torch.bmm(grad, weight) if ctx.needs_input_grad[0] else None
        grad_w = torch.bmm(grad.transpose(1, 2), x) if ctx.needs_input_grad[1] else None
        grad_b = grad.sum(dim=1) if ctx.has_bias and ctx.needs_input_grad[2] else None
        return grad_x, grad_w, grad_b


def _linear(x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
    """x (S, M, F) times weight (S, O, F)^T plus bias (S, O) -> (S, M, O)."""
    x = _aligned(x)
    if torch.is_grad_enabled() and weight.requires_grad and weight.shape[1] > weight.shape[2]:
        return _Linear.apply(x, weight, bias)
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
