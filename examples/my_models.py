"""Networks of your own, run through pantry's pipeline (README: "Bring your own model").

    PYTHONPATH=examples pantry train model._target_=my_models.GATv2Planner data=datasets/n5_s0

Nothing here is part of the `pantry` package: it is what a user writes. A network
either has pantry's forward, `forward(x (N, F), batch (N,), n_graphs) -> (N, 3)`, or
PyTorch Geometric's `forward(x, edge_index, batch)`, which pantry feeds with each
scene's complete graph (the edges `pantry.dataset.to_pyg` gives).
"""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.nn import GATv2Conv


class GATv2Planner(nn.Module):
    """Two GATv2 attention layers over the objects of a scene, then a linear head per object."""

    def __init__(self, in_features: int, n_classes: int, hidden: int = 32, heads: int = 2) -> None:
        super().__init__()
        self.conv1 = GATv2Conv(in_features, hidden, heads=heads)
        self.conv2 = GATv2Conv(hidden * heads, hidden, heads=1)
        self.head = nn.Linear(hidden, n_classes)

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor, batch: torch.Tensor) -> torch.Tensor:
        h = self.conv1(x, edge_index).relu()  # (N, hidden * heads)
        h = self.conv2(h, edge_index).relu()  # (N, hidden)
        return self.head(h)  # (N, n_classes)


class DeepSet(nn.Module):
    """Each object's features beside the sum over its scene: pantry's own forward, no PyG."""

    def __init__(self, in_features: int, n_classes: int, hidden: int = 32) -> None:
        super().__init__()
        self.phi = nn.Sequential(nn.Linear(in_features, hidden), nn.ReLU())
        self.rho = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_classes))

    def forward(self, x: torch.Tensor, batch: torch.Tensor, n_graphs: int) -> torch.Tensor:
        h = self.phi(x)  # (N, hidden)
        pooled = torch.zeros(n_graphs, h.shape[1]).index_add_(0, batch, h)  # (G, hidden)
        return self.rho(torch.cat([h, pooled[batch]], dim=1))  # (N, n_classes)
