"""The paper's input-independent reference: the GNN fed zeros instead of the scene."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor, nn

from pantry.keys import N_CLASSES
from pantry.model.gnn import GNN


class Baseline(nn.Module):
    """The GNN trained on zero features with the true labels.

    It sees only the graph's shape, so its accuracy is what a planner gets from
    the label frequencies alone; the GNN and MLP must beat it to have learnt from
    the positions.
    """

    def __init__(
        self,
        in_features: int = 6,  # kept so the zero input has the GNN's shape
        hidden: int = 50,  # same network as the GNN
        layers: int = 2,
        n_classes: int = N_CLASSES,
        aggr: str = "add",
    ) -> None:
        super().__init__()
        self.gnn = GNN(in_features, hidden, layers, n_classes, aggr)

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (N, n_classes) that depend on the graph sizes but never on x."""
        return self.gnn(torch.zeros_like(x), batch, n_graphs)  # (N, n_classes)

    def frozen(self, n: int) -> Callable[[Tensor], Tensor]:
        """Logits (n, n_classes) of one complete graph x (n, F), with the weights as they are now.

        They never depend on x: computed once here by `forward` itself, so they are its
        logits bit for bit, and a planning step costs nothing.
        """
        logits = self(torch.zeros(n, self.gnn.convs[0].in_channels), torch.zeros(n, dtype=torch.int64), 1)
        logits = logits.detach().clone()
        return lambda x: logits

    def frozen_numpy(self, n: int) -> Callable[[np.ndarray], np.ndarray]:
        """`frozen(n)` in numpy (float32 features in, float32 logits out): the same logits bit for bit."""
        logits = self.frozen(n)(None).numpy()
        return lambda x: logits
