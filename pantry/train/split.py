"""Train / test / validation splits by graph (the paper) or by episode (no leakage)."""

from __future__ import annotations

import torch

from pantry.dataset.tensors import GraphDataset

SPLITS = ("train", "test", "val")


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
