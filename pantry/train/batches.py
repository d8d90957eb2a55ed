"""Model inputs built once per run: mini-batches of the training split, whole splits to score.

Inputs carry a leading seed axis (S, ...), one slice per seed of a stack
(pantry/train/stack.py); a lone run is a stack of one. Datasets of one object
count are held dense, (S, G, n, F) features and (S, G, n) labels, so a
mini-batch is one index into each (a few microseconds) instead of
`GraphDataset.subset`'s node bookkeeping; mixed object counts keep `subset`
and train alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from pantry.dataset.tensors import GraphDataset


@dataclass
class Scored:
    """A whole split of every seed as one model input; the seeds' splits have equal shapes."""

    x: torch.Tensor  # (S, N, F)
    batch: torch.Tensor  # (N,), shared by the seeds
    n_graphs: int
    y: torch.Tensor  # (S, N)

    @classmethod
    def of(cls, parts: Sequence[GraphDataset], include_sizes: bool) -> Scored:
        first = parts[0]
        if any(not torch.equal(p.batch, first.batch) for p in parts[1:]):
            raise ValueError("stacked seeds need splits of the same graph sizes")
        x = torch.stack([p.features(include_sizes) for p in parts])
        return cls(x, first.batch, first.n_graphs, torch.stack([p.y for p in parts]))


def stackable(parts: Sequence[GraphDataset]) -> bool:
    """True when these training splits can share one stack: one object count, equal sizes."""
    sizes = {(p.n_graphs, *p.n_objects.unique().tolist()) for p in parts}
    return len(sizes) == 1 and len(next(iter(sizes))) == 2


@dataclass
class Batches:
    """Every seed's training split, ready to cut into mini-batches by graph index."""

    parts: Sequence[GraphDataset]
    include_sizes: bool
    x: torch.Tensor | None  # (S, G, n, F) when stackable, else None (a stack of one)
    y: torch.Tensor | None  # (S, G, n)

    @classmethod
    def of(cls, parts: Sequence[GraphDataset], include_sizes: bool) -> Batches:
        if not stackable(parts):
            if len(parts) != 1:
                raise ValueError("only training splits of one object count and size stack")
            return cls(parts, include_sizes, None, None)
        g, n = parts[0].n_graphs, int(parts[0].n_objects[0])
        x = torch.stack([p.features(include_sizes).reshape(g, n, -1) for p in parts])  # (S, G, n, F)
        y = torch.stack([p.y.reshape(g, n) for p in parts])  # (S, G, n)
        return cls(parts, include_sizes, x, y)

    @property
    def n_graphs(self) -> int:
        return self.parts[0].n_graphs

    def take(self, graphs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int, torch.Tensor]:
        """(x (S, N, F), batch (N,), n_graphs, y (S, N)) of each seed's graphs `graphs` (S, B)."""
        if self.x is None or self.y is None:
            sub = self.parts[0].subset(graphs[0])
            return sub.features(self.include_sizes)[None], sub.batch, sub.n_graphs, sub.y[None]
        s, g = graphs.shape
        n = self.x.shape[2]
        seeds = _seed_index(s)
        x = self.x[seeds, graphs].reshape(s, g * n, -1)  # (S, B n, F)
        return x, _graph_index(g, n), g, self.y[seeds, graphs].reshape(s, g * n)


_INDEX: dict[tuple, torch.Tensor] = {}


def _graph_index(g: int, n: int) -> torch.Tensor:
    """(g n,) graph index of each node; cached, since every full batch has the same one."""
    if ("graph", g, n) not in _INDEX:
        _INDEX[("graph", g, n)] = torch.arange(g).repeat_interleave(n)
    return _INDEX[("graph", g, n)]


def _seed_index(s: int) -> torch.Tensor:
    if ("seed", s) not in _INDEX:
        _INDEX[("seed", s)] = torch.arange(s).unsqueeze(1)  # (S, 1), broadcast against (S, B)
    return _INDEX[("seed", s)]
