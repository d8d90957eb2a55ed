"""GraphConv with PyTorch Geometric's semantics and a fast path for complete graphs."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

AGGREGATIONS = ("add", "mean")


class GraphConv(nn.Module):
    r"""One round of message passing in which each object sums what its neighbours hold.

    The paper's layer (section 4.1): every node keeps a transformed copy of itself and
    adds a second transform of the sum (or mean) of its neighbours' features,

    .. math::
        \mathbf{x}^{\prime}_i = \mathbf{\Theta}_1 \mathbf{x}_i + \mathbf{\Theta}_2
        \bigoplus_{j \in \mathcal{N}(i)} e_{j,i} \cdot \mathbf{x}_j

    with :math:`\bigoplus` the sum (``aggr="add"``, the paper's) or the mean
    (``aggr="mean"``: activations stay of one size whatever the object count) and
    :math:`e_{j,i}` an optional edge weight, 1 when not given. This is the operator of
    Morris et al. 2019 ("Weisfeiler and Leman go neural", arXiv:1810.02244) in the
    parameterisation of PyTorch Geometric's ``GraphConv``: :math:`\mathbf{\Theta}_2`
    is ``lin_rel`` and holds the only bias, :math:`\mathbf{\Theta}_1` is ``lin_root``,
    so state dicts move between the two layers unchanged (tests/model/test_graph_conv.py
    checks outputs and gradients against PyG's).

    It takes a graph in one of two forms, with the same result:

    * ``forward(x, edge_index, edge_weight=None)``: any graph; a message goes from
      ``edge_index[0]`` (its source j) to ``edge_index[1]`` (its target i).
    * ``forward(x, batch=batch, n_graphs=None)``: scenes as complete graphs without
      self loops, nodes of a graph contiguous. Nothing is gathered per edge: the
      neighbour sum of a node is its graph's sum minus itself, linear in the nodes.

    Args:
        in_channels: features per input node.
        out_channels: features per output node.
        aggr: ``"add"`` (default) or ``"mean"`` over the neighbours.
        bias: whether ``lin_rel`` learns a bias (default ``True``).

    Shapes:
        - **input:** ``x`` :math:`(N, F_{in})`; ``edge_index`` :math:`(2, E)` and
          ``edge_weight`` :math:`(E,)`, or ``batch`` :math:`(N,)` (``None``: one graph)
        - **output:** :math:`(N, F_{out})`
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        aggr: str = "add",
        bias: bool = True,
    ) -> None:
        super().__init__()
        if aggr not in AGGREGATIONS:
            raise ValueError(f"aggr must be one of {AGGREGATIONS}, got {aggr!r}")
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.aggr = aggr
        self.lin_rel = nn.Linear(in_channels, out_channels, bias=bias)
        self.lin_root = nn.Linear(in_channels, out_channels, bias=False)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-draw the weights as PyG does (``nn.Linear``'s Kaiming-uniform init)."""
        self.lin_rel.reset_parameters()
        self.lin_root.reset_parameters()

    def forward(
        self,
        x: Tensor,
        edge_index: Tensor | None = None,
        edge_weight: Tensor | None = None,
        *,
        batch: Tensor | None = None,
        n_graphs: int | None = None,
    ) -> Tensor:
        """Convolve ``x`` over ``edge_index``, or over complete graphs given by ``batch``."""
        if edge_index is not None:
            if batch is not None:
                raise ValueError("pass either edge_index or batch, got both")
            return self._forward_edges(x, edge_index, edge_weight)
        if edge_weight is not None:
            raise ValueError("edge_weight needs edge_index; complete graphs are unweighted")
        return self._forward_complete(x, batch, n_graphs)

    def _forward_edges(self, x: Tensor, edge_index: Tensor, edge_weight: Tensor | None) -> Tensor:
        source, target = edge_index[0], edge_index[1]  # (E,), (E,)
        message = x.index_select(0, source)  # (E, F)
        if edge_weight is not None:
            message = message * edge_weight.view(-1, 1)  # (E, F)
        aggregated = x.new_zeros(x.shape[0], x.shape[1]).index_add_(0, target, message)  # (N, F)
        if self.aggr == "mean":
            # PyG's mean divides by the number of incoming edges, not by their weights;
            # a node without any keeps a zero message.
            degree = torch.bincount(target, minlength=x.shape[0]).clamp_(min=1)  # (N,)
            aggregated = aggregated / degree.unsqueeze(1).to(x.dtype)  # (N, F)
        return self.lin_rel(aggregated) + self.lin_root(x)  # (N, out)

    def _forward_complete(self, x: Tensor, batch: Tensor | None, n_graphs: int | None) -> Tensor:
        n_nodes = x.shape[0]
        if batch is None:
            n, n_graphs = n_nodes, 1
        else:
            if n_graphs is None:
                n_graphs = int(batch.max()) + 1 if n_nodes else 0
            n = equal_graph_size(batch, n_graphs)
        if n is None:
            assert batch is not None and n_graphs is not None  # one graph is always equal-size
            return self._forward_mixed(x, batch, n_graphs)
        dense = x.reshape(n_graphs, n, self.in_channels)  # (G, n, F), a view when contiguous
        return self.forward_dense(dense).reshape(n_nodes, self.out_channels)  # (N, out)

    def forward_dense(self, x: Tensor) -> Tensor:
        """Convolve a batch of equal-size complete graphs laid out as (G, n, F) -> (G, n, out).

        The GNN keeps this layout across layers so that the graph-size check runs once.
        """
        n = x.shape[1]
        # With S the graph's feature sum and c = 1 (add) or 1 / (n - 1) (mean):
        #   x'_i = Θ1 x_i + c Θ2 (S - x_i) + b = (Θ1 - c Θ2) x_i + (c Θ2 S + b),
        # one node-level matmul with a combined weight plus one row per graph: half
        # the FLOPs of Θ1 x_i + Θ2 (S - x_i), and the fastest form measured
        # (benchmarks/graph_conv.py). A one-node graph has S = x_i, so the Θ2
        # terms cancel and Θ1 x_i + b remains, PyG's zero message.
        return dense_convolve(x, *self.dense_weights(n))

    def dense_weights(self, n: int) -> tuple[Tensor, Tensor, Tensor | None]:
        """(w_self, w_graph, bias) of `forward_dense` on graphs of n nodes (see its comment).

        A planning loop with fixed weights computes them once (`GNN.frozen`).
        """
        scale = 1.0 if self.aggr == "add" else 1.0 / max(n - 1, 1)
        w_rel, w_root = self.lin_rel.weight, self.lin_root.weight  # (out, F), (out, F)
        w_self = torch.sub(w_root, w_rel, alpha=scale)  # (out, F)
        w_graph = w_rel if scale == 1.0 else w_rel * scale  # (out, F)
        return w_self, w_graph, self.lin_rel.bias

    def _forward_mixed(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        # Graphs of different sizes: segment sums with index_add_, which needs no
        # ordering; rare in training, so plainness wins over the algebra above.
        graph_sum = x.new_zeros(n_graphs, x.shape[1]).index_add_(0, batch, x)  # (G, F)
        neighbour_sum = graph_sum.index_select(0, batch) - x  # (N, F)
        if self.aggr == "mean":
            size = torch.bincount(batch, minlength=n_graphs)  # (G,)
            # n - 1 neighbours; a one-node graph has none and its sum is already 0.
            neighbours = (size - 1).clamp_(min=1).to(x.dtype)  # (G,)
            neighbour_sum = neighbour_sum / neighbours.index_select(0, batch).unsqueeze(1)
        return self.lin_rel(neighbour_sum) + self.lin_root(x)  # (N, out)

    def extra_repr(self) -> str:
        return f"{self.in_channels}, {self.out_channels}, aggr={self.aggr!r}"


def dense_convolve(x: Tensor, w_self: Tensor, w_graph: Tensor, bias: Tensor | None) -> Tensor:
    """(G, n, F) -> (G, n, out): GraphConv.forward_dense with its combined weights given."""
    graph_sum = x.sum(dim=1, keepdim=True)  # (G, 1, F)
    graph_term = F.linear(graph_sum, w_graph, bias)  # (G, 1, out)
    return F.linear(x, w_self) + graph_term  # (G, n, out)


def equal_graph_size(batch: Tensor, n_graphs: int) -> int | None:
    """The common node count if ``batch`` is ``n_graphs`` equal contiguous blocks, else None.

    One O(N) comparison; it also rejects out-of-order nodes, which the dense
    (G, n, F) layout could not represent.
    """
    n_nodes = batch.shape[0]
    if n_graphs <= 0 or n_nodes % n_graphs:
        return None
    n = n_nodes // n_graphs
    expected = torch.arange(n_graphs, device=batch.device).unsqueeze(1).expand(n_graphs, n)
    return n if torch.equal(batch.view(n_graphs, n), expected.to(batch.dtype)) else None
