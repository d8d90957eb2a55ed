"""Complete graphs as dense (G, n, F) tensors: the layout the pairwise networks compute in."""

from __future__ import annotations

import torch
from torch import Tensor

from pantry.model.graph_conv import equal_graph_size


def dense_layout(x: Tensor, batch: Tensor, n_graphs: int) -> tuple[Tensor, Tensor | None, Tensor | None]:
    """(G, n_max, F) node features, the (G, n_max) mask of real nodes, and each node's rank.

    Graphs of one size, contiguous (every batch of a single-count dataset), come back as a
    view with mask and rank None; mixed sizes are padded to the largest with zeros, the
    mask says which slots hold nodes, and ``dense[batch, rank]`` is ``x`` again.
    """
    n = equal_graph_size(batch, n_graphs)
    if n is not None:
        return x.reshape(n_graphs, n, x.shape[1]), None, None
    sizes = torch.bincount(batch, minlength=n_graphs)  # (G,)
    n_max = int(sizes.max())
    order = torch.argsort(batch, stable=True)  # (N,) nodes grouped by graph, in input order
    starts = torch.cumsum(sizes, 0) - sizes  # (G,)
    rank = torch.empty_like(batch)  # (N,) position of each node in its graph
    rank[order] = torch.arange(x.shape[0], device=x.device) - starts[batch[order]]
    dense = x.new_zeros(n_graphs, n_max, x.shape[1])  # (G, n_max, F)
    dense[batch, rank] = x
    valid = torch.arange(n_max, device=x.device) < sizes.unsqueeze(1)  # (G, n_max)
    return dense, valid, rank


def flat_output(out: Tensor, batch: Tensor, rank: Tensor | None) -> Tensor:
    """(G, n, C) per-slot outputs back to the (N, C) nodes of :func:`dense_layout`'s input."""
    return out.reshape(-1, out.shape[-1]) if rank is None else out[batch, rank]
