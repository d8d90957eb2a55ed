"""GraphConv with PyTorch Geometric's semantics and a fast path for complete graphs."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

AGGREGATIONS = ("add", "mean")


class GraphConv(nn.Module):
    r"""The graph neural network operator from the `"Weisfeiler and Leman Go
    Neural: Higher-order Graph Neural Networks" <https://arxiv.org/abs/1810.02244>`_
    paper (Morris et al., 2019), as implemented by ``torch_geometric.nn.GraphConv``.

    .. math::
        \mathbf{x}^{\prime}_i = \mathbf{\Theta}_1 \mathbf{x}_i + \mathbf{\Theta}_2
        \bigoplus_{j \in \mathcal{N}(i)} e_{j,i} \cdot \mathbf{x}_j

    where :math:`\bigoplus` is a sum (``aggr="add"``) or a mean (``aggr="mean"``) and
    :math:`e_{j,i}` is the weight of the edge from source node :math:`j` to target
    node :math:`i` (default: :math:`1`). :math:`\mathbf{\Theta}_2` is ``lin_rel`` and
    carries the bias; :math:`\mathbf{\Theta}_1` is ``lin_root`` and has none, so a
    state dict of PyG's layer loads into this one and back.

    Two input forms give the same result:

    * ``forward(x, edge_index, edge_weight=None)``: any graph, messages flow from
      ``edge_index[0]`` (source :math:`j`) to ``edge_index[1]`` (target :math:`i`).
    * ``forward(x, batch=batch, n_graphs=None)``: a batch of complete graphs
      without self-loops (every node a neighbour of every other node of its graph,
      as in the paper's scenes). The neighbour sum is the graph's sum minus the
      node itself, so no edge list is built and the cost is linear in the nodes.

    Args:
        in_channels (int): Size of each input sample.
        out_channels (int): Size of each output sample.
        aggr (str, optional): The aggregation scheme to use
            (:obj:`"add"`, :obj:`"mean"`). (default: :obj:`"add"`)
        bias (bool, optional): If set to :obj:`False`, the layer will not learn
            an additive bias. (default: :obj:`True`)

    Shapes:
        - **input:**
          node features :math:`(|\mathcal{V}|, F_{in})`,
          edge indices :math:`(2, |\mathcal{E}|)` *(general form)*,
          edge weights :math:`(|\mathcal{E}|)` *(optional)*,
          or graph indices :math:`(|\mathcal{V}|)` *(complete-graph form; nodes of
          a graph contiguous; :obj:`None` means one graph)*
        - **output:** node features :math:`(|\mathcal{V}|, F_{out})`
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
        # Θ2 is linear, so it may act before the gather; do so when it shrinks the rows.
        transform_first = self.out_channels < self.in_channels
        h = F.linear(x, self.lin_rel.weight) if transform_first else x  # (N, C)
        message = h.index_select(0, source)  # (E, C)
        if edge_weight is not None:
            message = message * edge_weight.view(-1, 1)  # (E, C)
        aggregated = h.new_zeros(h.shape[0], h.shape[1]).index_add_(0, target, message)  # (N, C)
        if self.aggr == "mean":
            # PyG's mean divides by the number of incoming edges, not by their weights;
            # a node without any keeps a zero message.
            degree = torch.bincount(target, minlength=x.shape[0]).clamp_(min=1)  # (N,)
            aggregated = aggregated / degree.unsqueeze(1).to(x.dtype)  # (N, C)
        if transform_first:
            out = self.lin_root(x) + aggregated  # (N, out)
            return out if self.lin_rel.bias is None else out + self.lin_rel.bias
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
        scale = 1.0 if self.aggr == "add" else 1.0 / max(n - 1, 1)
        w_rel, w_root = self.lin_rel.weight, self.lin_root.weight  # (out, F), (out, F)
        graph_sum = x.sum(dim=1, keepdim=True)  # (G, 1, F)
        w_self = torch.sub(w_root, w_rel, alpha=scale)  # (out, F)
        w_graph = w_rel if scale == 1.0 else w_rel * scale  # (out, F)
        graph_term = F.linear(graph_sum, w_graph, self.lin_rel.bias)  # (G, 1, out)
        return F.linear(x, w_self) + graph_term  # (G, n, out)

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
