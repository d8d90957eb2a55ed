"""Networks that map a batch of scene graphs to per-object action logits.

Every network has ``forward(x (N, F) float32, batch (N,) int64, n_graphs) -> (N, C)``
so the trainer treats them alike; pick one by name with :func:`build_model`.
"""

from __future__ import annotations

from torch import nn

from pantry.model.attention import Attention
from pantry.model.baseline import Baseline
from pantry.model.geometric import Geometric
from pantry.model.gnn import GNN
from pantry.model.graph_conv import GraphConv
from pantry.model.learned import Learned
from pantry.model.mlp import MLP
from pantry.model.relational import Relational

MODELS: dict[str, type[nn.Module]] = {
    "gnn": GNN,
    "mlp": MLP,
    "baseline": Baseline,
    "relational": Relational,
    "attention": Attention,
    "geometric": Geometric,
    "learned": Learned,
}


def build_model(name: str, **kwargs: object) -> nn.Module:
    """The network registered as ``name`` in :data:`MODELS`, built with ``kwargs``."""
    if name not in MODELS:
        raise ValueError(f"model must be one of {sorted(MODELS)}, got {name!r}")
    return MODELS[name](**kwargs)


__all__ = [
    "MLP",
    "Attention",
    "GNN",
    "MODELS",
    "Geometric",
    "Baseline",
    "GraphConv",
    "Learned",
    "Relational",
    "build_model",
]
