"""The paper's input-independent reference: the GNN fed zeros instead of the scene."""

from __future__ import annotations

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
