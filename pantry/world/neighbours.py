"""Which objects are near each other: pairs found on a grid of cells, not by testing all pairs.

Every rule of the world and the expert relates boxes whose footprints come within the
gripper clearance of each other (DESIGN.md sections 2-3: touching, intersecting, resting
on, hemming in a side), and the pairwise models look no further either. In a scene that
grows with its object count (world=table_large) each object has a bounded number of such
neighbours, so the pairs worth computing grow as n, while all pairs grow as n^2.

`near_pairs` bins every box's footprint centre into square-ish cells as wide as the
widest box plus the reach, so two boxes within reach of each other lie in the same or
adjacent cells; one sort of the cell keys and three binary searches per box (the rows
below, at and above) list the candidates, and the exact footprint test keeps the pairs.
Batched: any number of scenes of n objects, each object with K boxes (now, at its goal),
at once, in plain numpy (the torch models pass their tensors' values; the pairs are
indices, nothing to differentiate).
"""

from __future__ import annotations

import numpy as np

# Cells are this much wider than the widest box plus the reach, so rounding in the binning
# cannot push two boxes within reach two cells apart.
CELL_MARGIN = 1e-9


def near_pairs(
    lo: np.ndarray, hi: np.ndarray, reach: float, valid: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(scene, i, j) of every ordered pair of objects i != j, in that order, that come within
    `reach` of each other: some box of i and some box of j have footprints whose gap (the
    larger of the x and y gaps, negative when they overlap) is at most `reach`.

    Args:
        lo, hi: box corners (B, n, 3) or (B, n, K, 3) for K boxes per object; only x and
            y are read.
        reach: metres, >= 0.
        valid: (B, n) bool, objects that take part (padding of mixed-size batches: False).

    Returns:
        Three int64 arrays (P,), sorted by scene, then i, then j; each pair appears as
        (i, j) and (j, i).
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if lo.ndim == 3:
        lo, hi = lo[:, :, None], hi[:, :, None]
    if lo.ndim != 4 or lo.shape != hi.shape or lo.shape[-1] < 2:
        raise ValueError(f"expected corners (B, n, 3) or (B, n, K, 3), got {lo.shape} and {hi.shape}")
    if not reach >= 0:
        raise ValueError(f"reach must be >= 0, got {reach!r}")
    n_scenes, n, k = lo.shape[:3]
    obj = np.repeat(np.arange(n_scenes * n), k)  # the object (scene * n + i) of each box
    box_lo, box_hi = lo[..., :2].reshape(-1, 2), hi[..., :2].reshape(-1, 2)
    if valid is not None:
        keep = np.repeat(np.asarray(valid, dtype=bool).reshape(-1), k)
        obj, box_lo, box_hi = obj[keep], box_lo[keep], box_hi[keep]
    empty = np.zeros(0, dtype=np.int64)
    if len(obj) < 2:
        return empty, empty, empty
    centre = (box_lo + box_hi) / 2
    cell = ((box_hi - box_lo).max(axis=0) + reach) * (1 + CELL_MARGIN) + CELL_MARGIN  # (2,)
    # cell coordinates from 1, so that the columns and rows either side stay inside the key's range
    cx, cy = (np.floor((centre - centre.min(axis=0)) / cell).astype(np.int64) + 1).T
    nx, ny = int(cx.max()) + 2, int(cy.max()) + 2
    row = (obj // n) * ny + cy  # (scene, row of cells)
    key = row * nx + cx
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    firsts, seconds = [], []
    for dy in (-1, 0, 1):  # the row below, this one, the one above: three columns each
        middle = (row + dy) * nx + cx
        start = np.searchsorted(sorted_key, middle - 1, side="left")
        stop = np.searchsorted(sorted_key, middle + 1, side="right")
        counts = stop - start
        total = int(counts.sum())
        if not total:
            continue
        first = np.repeat(np.arange(len(obj)), counts)
        offsets = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        firsts.append(first)
        seconds.append(order[np.repeat(start, counts) + offsets])
    if not firsts:
        return empty, empty, empty
    a, b = np.concatenate(firsts), np.concatenate(seconds)
    other = obj[a] != obj[b]
    a, b = a[other], b[other]
    over = np.minimum(box_hi[a], box_hi[b]) - np.maximum(box_lo[a], box_lo[b])  # (C, 2)
    close = np.all(over >= -reach, axis=1)
    count = n_scenes * n
    pairs = np.unique(obj[a[close]] * count + obj[b[close]])  # object pairs, once, sorted
    first_obj, second_obj = pairs // count, pairs % count
    return first_obj // n, first_obj % n, second_obj % n


def all_pairs(n_scenes: int, n: int, valid: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """(scene, i, j) of every ordered pair i != j in the same order as `near_pairs`."""
    s, i, j = np.nonzero(np.broadcast_to(~np.eye(n, dtype=bool), (n_scenes, n, n)))
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        keep = valid[s, i] & valid[s, j]
        s, i, j = s[keep], i[keep], j[keep]
    return s, i, j
