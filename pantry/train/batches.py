"""Model inputs built once per run: mini-batches of the training split, whole splits to score.

A dataset of one object count is held dense, (G, n, F) features and (G, n)
labels, so a mini-batch is one index into each (a few microseconds) instead of
`GraphDataset.subset`'s node bookkeeping; mixed object counts keep `subset`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from pantry.dataset.tensors import GraphDataset


@dataclass
class Scored:
    """A whole split as one model input."""

    x: torch.Tensor  # (N, F)
    batch: torch.Tensor  # (N,)
    n_graphs: int
    y: torch.Tensor  # (N,)

    @classmethod
    def of(cls, part: GraphDataset, include_sizes: bool) -> Scored:
        return cls(part.features(include_sizes), part.batch, part.n_graphs, part.y)


@dataclass
class Batches:
    """The training split, ready to cut into mini-batches by graph index."""

    part: GraphDataset
    include_sizes: bool
    x: torch.Tensor | None  # (G, n, F) when every graph has n nodes, else None
    y: torch.Tensor | None  # (G, n)

    @classmethod
    def of(cls, part: GraphDataset, include_sizes: bool) -> Batches:
        sizes = part.n_objects.unique()
        if len(sizes) != 1:
            return cls(part, include_sizes, None, None)
        n = int(sizes[0])
        x = part.features(include_sizes).reshape(part.n_graphs, n, -1)  # (G, n, F)
        return cls(part, include_sizes, x, part.y.reshape(part.n_graphs, n))

    @property
    def n_graphs(self) -> int:
        return self.part.n_graphs

    def take(self, graphs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int, torch.Tensor]:
        """(x (N, F), batch (N,), n_graphs, y (N,)) of the graphs at `graphs`, in that order."""
        if self.x is None or self.y is None:
            sub = self.part.subset(graphs)
            return sub.features(self.include_sizes), sub.batch, sub.n_graphs, sub.y
        g, n = len(graphs), self.x.shape[1]
        batch = _graph_index(g, n)
        return self.x[graphs].reshape(g * n, -1), batch, g, self.y[graphs].reshape(g * n)


_GRAPH_INDEX: dict[tuple[int, int], torch.Tensor] = {}


def _graph_index(g: int, n: int) -> torch.Tensor:
    """(g n,) graph index of each node; cached, since every full batch has the same one."""
    key = (g, n)
    if key not in _GRAPH_INDEX:
        _GRAPH_INDEX[key] = torch.arange(g).repeat_interleave(n)
    return _GRAPH_INDEX[key]
