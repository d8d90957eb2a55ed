"""Model inputs built once per run: mini-batches of the training split, whole splits to score.

Inputs carry a leading seed axis (S, ...), one slice per seed of a stack
(pantry/train/stack.py); a lone run is a stack of one. Every split is held once,
dense per object count: (S, G_n, n, F) features and (S, G_n, n) labels for each
count n it holds, so a mini-batch is one index into one count's tensors (a few
microseconds, no per-batch node bookkeeping, no padding) and nothing is copied
per epoch. 200k states of 1-10 objects are about 40 MB of features.

A training split of one count cuts its seeds' orders into batches as they come.
A split of mixed counts (which trains alone: its seeds' per-count sizes differ)
keeps one count per batch: each count's graphs, in the epoch's order, cut into
batches, the batches taken in the order of their first graph in it, so counts
interleave through the epoch as the order falls.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import torch

from pantry.dataset.tensors import GraphDataset

SCORE_PAIRS = 1 << 16  # object pairs per scoring pass: a (G, n, n, H) tensor stays ~16 MB


@dataclass
class Bucket:
    """The graphs of one object count `n` of every seed's split, dense."""

    n: int
    graphs: torch.Tensor  # (S, G_n) their indices in each seed's split
    x: torch.Tensor  # (S, G_n, n, F)
    y: torch.Tensor  # (S, G_n, n)


def buckets_of(
    parts: Sequence[GraphDataset], include_sizes: bool, include_world: bool = False
) -> dict[int, Bucket]:
    """Each seed's split grouped by object count; every seed must hold as many graphs of each count."""
    counts = [dict(zip(*(t.tolist() for t in p.n_objects.unique(return_counts=True)))) for p in parts]
    if any(c != counts[0] for c in counts[1:]):
        raise ValueError("stacked seeds need splits of the same graph sizes")
    found = {}
    for n in sorted(counts[0]):
        graphs = torch.stack([torch.nonzero(p.n_objects == n).flatten() for p in parts])  # (S, G_n)
        # A split of one count is its own bucket, in order: no copy of it to take the subset
        subs = [p if len(g) == p.n_graphs else p.subset(g) for p, g in zip(parts, graphs)]
        x = _stack(
            [s.features(include_sizes, include_world).reshape(len(g), n, -1) for s, g in zip(subs, graphs)]
        )
        y = _stack([s.y.reshape(len(g), n) for s, g in zip(subs, graphs)])
        found[n] = Bucket(n, graphs, x, y)
    return found


def _stack(tensors: list[torch.Tensor]) -> torch.Tensor:
    # a lone seed's tensor gains its seed axis as a view: a large split is not held twice
    return tensors[0].unsqueeze(0) if len(tensors) == 1 else torch.stack(tensors)


@dataclass
class Scored:
    """A whole split of every seed, scored in passes of one object count."""

    buckets: dict[int, Bucket]
    nodes: dict[int, torch.Tensor]  # n -> (G_n n,) where the bucket's nodes sit in the split
    y: torch.Tensor  # (S, N) in the split's node order

    @classmethod
    def of(cls, parts: Sequence[GraphDataset], include_sizes: bool, include_world: bool = False) -> Scored:
        first = parts[0]
        if any(not torch.equal(p.batch, first.batch) for p in parts[1:]):
            raise ValueError("stacked seeds need splits of the same graph sizes")
        buckets = buckets_of(parts, include_sizes, include_world)
        ptr = first.ptr
        nodes = {
            n: (ptr[b.graphs[0]].unsqueeze(1) + torch.arange(n)).flatten()  # (G_n n,)
            for n, b in buckets.items()
        }
        return cls(buckets, nodes, _stack([p.y for p in parts]))

    def logits(self, model) -> torch.Tensor:
        """(S, N, C) logits of `model` (a StackedModel) for every node, in the split's order."""
        out: torch.Tensor | None = None
        for n, bucket in self.buckets.items():
            s, g = bucket.graphs.shape
            step = max(1, SCORE_PAIRS // (n * n))
            pieces = []
            for start in range(0, g, step):
                x = bucket.x[:, start : start + step]  # (S, b, n, F)
                b = x.shape[1]
                pieces.append(model(x.reshape(s, b * n, -1), _graph_index(b, n), b))  # (S, b n, C)
            logits = torch.cat(pieces, dim=1)
            if out is None:
                out = logits.new_empty(s, self.y.shape[1], logits.shape[-1])
            out[:, self.nodes[n]] = logits
        assert out is not None
        return out


def stackable(parts: Sequence[GraphDataset]) -> bool:
    """True when these training splits can share one stack: one object count, equal sizes."""
    sizes = {(p.n_graphs, *p.n_objects.unique().tolist()) for p in parts}
    return len(sizes) == 1 and len(next(iter(sizes))) == 2


@dataclass
class Batches:
    """Every seed's training split, dense per object count, ready to cut into mini-batches."""

    buckets: dict[int, Bucket]
    n_graphs: int
    row: torch.Tensor  # (G,) each graph's row in its count's bucket (the first seed's split)
    count: torch.Tensor  # (G,) each graph's object count (the first seed's split)

    @classmethod
    def of(cls, parts: Sequence[GraphDataset], include_sizes: bool, include_world: bool = False) -> Batches:
        if not stackable(parts) and len(parts) != 1:
            raise ValueError("only training splits of one object count and size stack")
        buckets = buckets_of(parts, include_sizes, include_world)
        first = parts[0]
        row = torch.empty(first.n_graphs, dtype=torch.int64)
        for b in buckets.values():
            row[b.graphs[0]] = torch.arange(b.graphs.shape[1])
        return cls(buckets, first.n_graphs, row, first.n_objects.clone())

    @property
    def x(self) -> torch.Tensor | None:
        """(S, G, n, F) when the split holds one object count, else None."""
        return next(iter(self.buckets.values())).x if len(self.buckets) == 1 else None

    def take(self, graphs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, int, torch.Tensor]:
        """(x (S, N, F), batch (N,), n_graphs, y (S, N)) of each seed's graphs `graphs` (S, B),
        all of one object count."""
        s, g = graphs.shape
        n = int(self.count[graphs[0, 0]])
        bucket = self.buckets[n]
        rows = self.row[graphs] if len(self.buckets) > 1 else graphs  # one count: rows are indices
        # One index_select over the seeds' buckets laid end to end: the same copy as indexing
        # x[seeds, rows], at half its cost for a stack of ten.
        count = bucket.x.shape[1]
        flat = (rows + _seed_offsets(s, count)).flatten()  # (S B,) rows of the (S G_n, ...) view
        x = bucket.x.view(s * count, -1).index_select(0, flat).view(s, g * n, -1)  # (S, B n, F)
        y = bucket.y.view(s * count, n).index_select(0, flat).view(s, g * n)
        return x, _graph_index(g, n), g, y

    def batches(self, orders: torch.Tensor, size: int) -> Iterator[torch.Tensor]:
        """The graph indices (S, B) of each mini-batch of one epoch, from each seed's order (S, G)."""
        if len(self.buckets) == 1:
            for start in range(0, orders.shape[1], size):
                yield orders[:, start : start + size]
            return
        order = orders[0]  # mixed counts train alone
        counts = self.count[order]
        chunks = []
        for n in self.buckets:
            where = torch.nonzero(counts == n).flatten()  # positions in the order, ascending
            for start in range(0, len(where), size):
                chunks.append((int(where[start]), order[where[start : start + size]]))
        for _, graphs in sorted(chunks, key=lambda c: c[0]):
            yield graphs.unsqueeze(0)


_INDEX: dict[tuple, torch.Tensor] = {}


def _graph_index(g: int, n: int) -> torch.Tensor:
    """(g n,) graph index of each node; cached, since every full batch has the same one."""
    if ("graph", g, n) not in _INDEX:
        _INDEX[("graph", g, n)] = torch.arange(g).repeat_interleave(n)
    return _INDEX[("graph", g, n)]


def _seed_offsets(s: int, count: int) -> torch.Tensor:
    """(S, 1) where each seed's rows start when S buckets of `count` rows lie end to end."""
    if ("seed", s, count) not in _INDEX:
        _INDEX[("seed", s, count)] = (torch.arange(s) * count).unsqueeze(1)
    return _INDEX[("seed", s, count)]
