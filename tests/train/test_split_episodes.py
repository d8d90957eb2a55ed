"""`split=episode` (the default): no episode's states on both sides of any split, whatever the data."""

from __future__ import annotations

import dataclasses

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from pantry.cli.app import compose_config, to_schema
from pantry.config import ReproduceConfig, TrainConfig
from pantry.dataset.tensors import GraphDataset
from pantry.train.split import split_indices


def _dataset(episode_lengths: list[int], order: list[int]) -> GraphDataset:
    """Graphs of one node each whose episode ids follow `episode_lengths`, in the graph order `order`
    (episodes need not be contiguous, as in concatenated or shuffled data)."""
    episode = torch.repeat_interleave(torch.arange(len(episode_lengths)), torch.tensor(episode_lengths))
    episode = episode[torch.tensor(order)] if order else episode
    g = len(episode)
    zeros = torch.zeros(g, 3)
    return GraphDataset(zeros, zeros, zeros, torch.zeros(g, dtype=torch.int64), torch.arange(g),
                        torch.ones(g, dtype=torch.int64), episode)  # fmt: skip


@st.composite
def datasets(draw) -> GraphDataset:
    lengths = draw(st.lists(st.integers(1, 12), min_size=1, max_size=40))
    shuffle = draw(st.booleans())
    order = draw(st.permutations(range(sum(lengths)))) if shuffle else []
    return _dataset(lengths, list(order))


@settings(max_examples=200, deadline=None)
@given(
    data=datasets(),
    train=st.floats(0.05, 0.95),
    test=st.floats(0.0, 0.5),
    seed=st.integers(0, 2**31 - 1),
)
def test_episode_split_never_puts_one_episode_on_two_sides(data, train, test, seed) -> None:
    test = min(test, 1.0 - train)
    splits = split_indices(data, "episode", train, test, seed)
    owner: dict[int, str] = {}
    for name, idx in splits.items():
        for episode in data.episode[idx].tolist():
            assert owner.setdefault(episode, name) == name, (
                f"episode {episode} in {owner[episode]} and {name}"
            )
    # every graph lands in exactly one split
    every = torch.cat(list(splits.values()))
    assert sorted(every.tolist()) == list(range(data.n_graphs))


def test_the_graph_split_does_mix_episodes() -> None:
    """The paper's split by state: the leak the episode split exists to avoid (a sanity check of the test)."""
    data = _dataset([10] * 20, [])
    splits = split_indices(data, "graph", 0.7, 0.2, seed=0)
    train, test = (set(data.episode[splits[s]].tolist()) for s in ("train", "test"))
    assert train & test


def test_episode_is_the_default_split_of_train_and_reproduce() -> None:
    assert to_schema(compose_config("train", [])).split == "episode"
    assert to_schema(compose_config("reproduce", ["profile=smoke"])).split == "graph"  # the paper's, said so
    defaults = {c: {f.name: f.default for f in dataclasses.fields(c)} for c in (TrainConfig, ReproduceConfig)}
    assert defaults[TrainConfig]["split"] == defaults[ReproduceConfig]["split"] == "episode"
