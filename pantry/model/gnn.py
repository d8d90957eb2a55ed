"""The paper's graph network: GraphConv layers with ReLU, then a per-node linear read-out."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch.nn.functional as F
from torch import Tensor, nn

from pantry.keys import N_CLASSES
from pantry.model.graph_conv import GraphConv, dense_convolve, equal_graph_size


class GNN(nn.Module):
    """Per-object action logits for scenes seen as complete graphs (paper section 4.1).

    With the defaults: GraphConv(6→50), ReLU, GraphConv(50→50), ReLU, Linear(50→3).
    """

    def __init__(
        self,
        in_features: int = 6,  # start and goal position, (x, y, z) each
        hidden: int = 50,  # the paper's <6, 50> and <50, 50> weight matrices
        layers: int = 2,  # the paper stacks two GraphConv layers
        n_classes: int = N_CLASSES,  # target, leave, intermediate
        aggr: str = "add",  # PyG's default; "mean" keeps activations flat in n
    ) -> None:
        super().__init__()
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers!r}")
        widths = [in_features] + [hidden] * layers
        self.convs = nn.ModuleList(
            GraphConv(a, b, aggr=aggr) for a, b in zip(widths[:-1], widths[1:], strict=True)
        )
        self.head = nn.Linear(hidden, n_classes)

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (N, n_classes) for node features x (N, F) of n_graphs complete graphs."""
        n = equal_graph_size(batch, n_graphs)
        if n is None:  # scenes of different sizes: each layer takes segment sums
            h = x  # (N, F)
            for conv in self.convs:
                h = conv(h, batch=batch, n_graphs=n_graphs).relu()  # (N, hidden)
            return self.head(h)  # (N, n_classes)
        # Equal sizes (every training batch): check once, stay in (G, n, F) throughout.
        h = x.reshape(n_graphs, n, x.shape[1])  # (G, n, F)
        for conv in self.convs:
            h = conv.forward_dense(h).relu_()  # (G, n, hidden); in place: h is fresh
        return self.head(h).reshape(x.shape[0], -1)  # (N, n_classes)

    def frozen(self, n: int) -> Callable[[Tensor], Tensor]:
        """Logits (n, n_classes) of one complete graph x (n, F), with the weights as they are now.

        The planning loop's form of `forward` (weights do not change during a rollout):
        each layer's combined weights are computed once here instead of in every call,
        and the one-graph layout needs no check. The same operations on the same
        values as `forward`, so the same logits bit for bit (tests compare them).
        """
        layers = [conv.dense_weights(n) for conv in self.convs]
        head_weight, head_bias = self.head.weight, self.head.bias

        def logits(x: Tensor) -> Tensor:
            h = x.reshape(1, n, x.shape[1])  # (1, n, F)
            for w_self, w_graph, bias in layers:
                h = dense_convolve(h, w_self, w_graph, bias).relu_()  # (1, n, hidden)
            return F.linear(h, head_weight, head_bias).reshape(n, -1)  # (n, n_classes)

        return logits

    def frozen_numpy(self, n: int) -> Callable[[np.ndarray], np.ndarray]:
        """`frozen(n)` in numpy: float32 features (n, F) in, float32 logits (n, n_classes) out.

        The planning loop's fastest form: at n = 15 each of forward's dozen tensor
        operations costs torch a few microseconds of dispatch, numpy about one. The
        same algebra with the same float32 weights, but numpy's matrix products sum in
        another order than torch's, so the logits agree within float32 rounding, not
        bit for bit (tests bound the difference and compare the argmax).
        """
        layers = []
        for conv in self.convs:
            w_self, w_graph, bias = conv.dense_weights(n)
            both = np.concatenate([_matrix(w_self), _matrix(w_graph)], axis=1)  # (F, 2 hidden)
            layers.append((both, w_self.shape[0], 0.0 if bias is None else _vector(bias)))
        head_weight, head_bias = _matrix(self.head.weight), _vector(self.head.bias)

        def logits(x: np.ndarray) -> np.ndarray:
            h = x  # (n, F)
            for both, hidden, bias in layers:
                # x_i W_self + (sum_j x_j) W_graph + b, the graph sum taken after the product
                # (the same algebra: one matrix product for both terms)
                products = h @ both  # (n, 2 hidden)
                graph_term = products[:, hidden:].sum(axis=0) + bias  # (hidden,)
                h = products[:, :hidden] + graph_term  # (n, hidden)
                np.maximum(h, 0.0, out=h)  # ReLU
            return h @ head_weight + head_bias  # (n, n_classes)

        return logits


def _matrix(weight) -> np.ndarray:
    """A linear layer's (out, in) weight as the contiguous (in, out) float32 array `x @ w` wants."""
    return np.ascontiguousarray(weight.detach().numpy().T)


def _vector(bias) -> np.ndarray:
    return bias.detach().numpy().copy()
