"""Splits partition the states: no state (split=graph) and no episode (split=episode) on two sides.

Built on a hand-made dataset of episodes of uneven length, so the expected sizes
and the episode boundaries are known without running the code under test.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from pantry.train.split import split_indices

LENGTHS = [3, 7, 1, 4, 9, 2, 6, 5, 8, 2, 3, 10, 4, 6, 1, 7, 5, 3, 9, 5]  # 100 states, 20 episodes


def dataset(lengths: list[int] = LENGTHS) -> SimpleNamespace:
    episode = torch.cat([torch.full((k,), e, dtype=torch.int32) for e, k in enumerate(lengths)])
    return SimpleNamespace(n_graphs=len(episode), episode=episode)


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_graph_split_is_a_partition_of_the_states(seed: int) -> None:
    data = dataset()
    splits = split_indices(data, "graph", 0.7, 0.2, seed=seed)
    parts = [set(splits[name].tolist()) for name in ("train", "test", "val")]
    assert [len(p) for p in parts] == [70, 20, 10]  # round(0.7 * 100), round(0.2 * 100), the rest
    assert [len(splits[name]) for name in ("train", "test", "val")] == [70, 20, 10]  # no repeats
    assert not parts[0] & parts[1] and not parts[0] & parts[2] and not parts[1] & parts[2]
    assert parts[0] | parts[1] | parts[2] == set(range(100))
    assert sorted(splits["test"].tolist()) != list(range(70, 90))  # shuffled, not the tail


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_episode_split_keeps_every_episode_on_one_side(seed: int) -> None:
    data = dataset()
    splits = split_indices(data, "episode", 0.7, 0.2, seed=seed)
    states = [set(splits[name].tolist()) for name in ("train", "test", "val")]
    assert states[0] | states[1] | states[2] == set(range(100))
    assert sum(len(s) for s in states) == 100
    sides = [set(data.episode[splits[name]].tolist()) for name in ("train", "test", "val")]
    assert not sides[0] & sides[1] and not sides[0] & sides[2] and not sides[1] & sides[2]
    # whole episodes: a side holds every state of each episode it has
    for side, idx in zip(sides, (splits[n] for n in ("train", "test", "val"))):
        assert len(idx) == sum(LENGTHS[e] for e in side)
    assert len(splits["train"]) >= 70 and len(splits["test"]) >= 1  # boundaries move forward


def test_episode_split_of_one_long_episode_puts_it_on_one_side() -> None:
    data = dataset([50, 1, 1])
    splits = split_indices(data, "episode", 0.7, 0.2, seed=0)
    sides = {name: set(data.episode[idx].tolist()) for name, idx in splits.items()}
    assert sum(0 in s for s in sides.values()) == 1
