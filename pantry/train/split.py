"""Train / test / validation splits by graph (the paper) or by episode (no leakage)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch

from pantry import keys
from pantry.dataset.tensors import GraphDataset
from pantry.errors import PantryError
from pantry.outputs import read_manifest, verify_files

SPLITS = keys.SPLIT_NAMES


def split_indices(
    data: GraphDataset, mode: str, train_fraction: float, test_fraction: float, seed: int
) -> dict[str, torch.Tensor]:
    """Graph indices of each split, drawn with `seed`.

    `graph` shuffles states, as the paper does: consecutive states of one episode
    (which differ by a single move) can land on both sides. `episode` shuffles
    whole episodes instead, filling train then test to their share of graphs.
    """
    gen = torch.Generator().manual_seed(seed)
    total = data.n_graphs
    if mode == "graph":
        order = torch.randperm(total, generator=gen)
    elif mode == "episode":
        episodes = torch.unique(data.episode)
        shuffled = episodes[torch.randperm(len(episodes), generator=gen)]
        # rank of each graph's episode in the shuffled order; stable sort keeps step order
        rank = torch.empty(int(episodes.max()) + 1, dtype=torch.int64)
        rank[shuffled] = torch.arange(len(shuffled))
        order = torch.sort(rank[data.episode], stable=True).indices
    else:
        raise ValueError(f"split must be 'graph' or 'episode', got {mode!r}")
    n_train = round(train_fraction * total)
    n_test = round(test_fraction * total)
    if mode == "episode":
        # move each boundary forward to the next episode start
        ep = data.episode[order]
        n_train = _episode_boundary(ep, n_train)
        n_test = _episode_boundary(ep, n_train + n_test) - n_train
    return {
        "train": order[:n_train],
        "test": order[n_train : n_train + n_test],
        "val": order[n_train + n_test :],
    }


def _episode_boundary(episodes: torch.Tensor, cut: int) -> int:
    while 0 < cut < len(episodes) and episodes[cut] == episodes[cut - 1]:
        cut += 1
    return cut


def split_table(datasets: list[str], counts: list[int], splits: dict[str, torch.Tensor]) -> pa.Table:
    """split.parquet: (dataset, graph_id, split) for every state, in dataset then graph_id order.

    `counts[k]` is the number of states of `datasets[k]`; the run concatenated them in
    that order, so global graph index g is graph_id g - offset of its dataset.
    """
    total = int(sum(counts))
    names = np.empty(total, dtype=object)
    for name, index in splits.items():
        names[index.numpy()] = name
    offsets = np.concatenate([[0], np.cumsum(counts)])
    return pa.table(
        {
            keys.SPLIT_DATASET: pa.array(np.repeat(np.array(datasets, dtype=object), counts), pa.string()),
            keys.GRAPH_ID: pa.array(np.arange(total) - np.repeat(offsets[:-1], counts), pa.int32()),
            keys.SPLIT: pa.array(names, pa.string()),
        }
    )


def read_split(run: str | Path, split: str) -> dict[str, np.ndarray]:
    """{dataset path: graph ids} of one split of run folder `run` (from its split.parquet)."""
    path = Path(run) / keys.SPLIT_FILE
    if split not in SPLITS:
        raise PantryError(f"split must be one of {SPLITS}, got {split!r}")
    if not path.is_file():
        raise PantryError(f"run {str(run)!r} has no {keys.SPLIT_FILE} (trained by an older pantry?)")
    manifest = read_manifest(path.parent)
    if manifest is not None:  # as the run wrote it: a changed split would score the wrong states
        verify_files(path.parent, manifest, [keys.SPLIT_FILE], what=f"run {str(path.parent)!r}")
    try:
        table = pq.read_table(path, columns=[keys.SPLIT_DATASET, keys.GRAPH_ID, keys.SPLIT])
    except (pa.ArrowException, OSError) as err:
        raise PantryError(f"{str(path)!r} is not a readable split file: {err}") from None
    chosen = table.filter(pc.equal(table.column(keys.SPLIT), split))
    datasets = chosen.column(keys.SPLIT_DATASET).to_numpy(zero_copy_only=False)
    ids = chosen.column(keys.GRAPH_ID).to_numpy()
    return {d: ids[datasets == d] for d in dict.fromkeys(table.column(keys.SPLIT_DATASET).to_pylist())}
