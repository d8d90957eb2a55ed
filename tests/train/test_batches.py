"""Mini-batches of mixed object counts, one count per batch, and splits scored per count."""

from __future__ import annotations

import torch

from pantry.dataset import write_dataset
from pantry.dataset.tensors import concat_datasets, load_dataset
from pantry.model.relational import Relational
from pantry.train.batches import Batches, Scored
from pantry.train.stack import StackedModel
from tests.conftest import generate_config


def mixed(tmp_path) -> torch.Tensor:
    parts = []
    for n, g in ((1, 7), (3, 20), (5, 13)):
        write_dataset(tmp_path / f"n{n}", generate_config(f"n_objects={n}", f"n_graphs={g}", "seed=2"))
        parts.append(load_dataset(tmp_path / f"n{n}"))
    data = concat_datasets(parts)
    return data.subset(torch.randperm(data.n_graphs, generator=torch.Generator().manual_seed(0)))


def test_an_epoch_of_mixed_counts_takes_every_graph_once_one_count_per_batch(tmp_path) -> None:
    data = mixed(tmp_path)
    batches = Batches.of([data], include_sizes=True)
    order = torch.randperm(data.n_graphs, generator=torch.Generator().manual_seed(1)).unsqueeze(0)
    seen = []
    for graphs in batches.batches(order, 8):
        x, batch, n_graphs, y = batches.take(graphs)
        sub = data.subset(graphs[0])
        assert len(set(sub.n_objects.tolist())) == 1 and n_graphs == len(graphs[0]) <= 8
        assert torch.equal(batch, sub.batch) and torch.equal(y[0], sub.y)
        assert torch.equal(x[0], sub.features(True))
        seen += graphs[0].tolist()
    assert sorted(seen) == list(range(data.n_graphs))


def test_a_mixed_split_scores_as_the_model_on_the_whole_split(tmp_path) -> None:
    data = mixed(tmp_path)
    torch.manual_seed(0)
    model = Relational(in_features=9, hidden=16, layers=2)
    with torch.no_grad():
        whole = model(data.features(True), data.batch, data.n_graphs)  # padded, nodes in order
        got = Scored.of([data], True).logits(StackedModel([model], vectorise=False))[0]
    assert torch.allclose(got, whole, atol=1e-5)
