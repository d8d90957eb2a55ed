"""Which pairs of objects a pairwise model relates: those within reach, found without all pairs.

A model whose messages flow only between boxes near each other (pantry.model.geometric)
need not compute the n x n pairs it would mask away. `close_pairs` lists the ordered
pairs (graph, receiver, sender) whose boxes come closer than `reach`, with the same
comparison, in the tensors' own dtype, that the all-pairs form makes, so the pairs are
exactly the ones it would keep: `pantry.world.neighbours.near_pairs` (a grid search in
float64) proposes a slightly wider set, and the exact test here trims it.
"""

from __future__ import annotations

import torch
from torch import Tensor

from pantry.world.neighbours import near_pairs

# The grid search runs in float64 on float32 boxes; its reach is this much wider (metres),
# far above float32's rounding of coordinates of a few metres, so no close pair is missed.
SEARCH_MARGIN = 1e-4


def footprint_gaps(lo_i: Tensor, hi_i: Tensor, lo_j: Tensor, hi_j: Tensor) -> Tensor:
    """Gap between footprints (the larger of the x and y gaps, negative when they overlap),
    of boxes broadcast against each other (last axis x, y, z)."""
    over = torch.minimum(hi_i[..., :2], hi_j[..., :2]) - torch.maximum(lo_i[..., :2], lo_j[..., :2])
    return -torch.minimum(over[..., 0], over[..., 1])


def close_pairs(lo: Tensor, hi: Tensor, reach: float, valid: Tensor | None = None) -> tuple[Tensor, ...]:
    """(graph, i, j) int64 (E,) each: the ordered pairs i != j of valid objects of which some
    box of i and some box of j have a footprint gap below `reach`, sorted by graph, i, j.

    Args:
        lo, hi: box corners (G, n, K, 3) (K boxes per object: now, at the goal).
        reach: metres.
        valid: (G, n) bool, False for padding.
    """
    with torch.no_grad():
        search = near_pairs(
            lo.detach().cpu().double().numpy(),
            hi.detach().cpu().double().numpy(),
            reach + SEARCH_MARGIN,
            None if valid is None else valid.cpu().numpy(),
        )
        g, i, j = (torch.from_numpy(a).to(lo.device) for a in search)
        # the all-pairs form's test: some pair of the two objects' boxes closer than `reach`
        gaps = footprint_gaps(
            lo[g, i][:, :, None], hi[g, i][:, :, None], lo[g, j][:, None], hi[g, j][:, None]
        )
        keep = (gaps < reach).flatten(1).any(dim=1)
    return g[keep], i[keep], j[keep]
