"""Accuracy, per-class recall and the confusion matrix of a hand-made prediction."""

from __future__ import annotations

import math

import torch

from pantry.train.metrics import confusion, summarise, summarise_stack


def test_summary_of_a_hand_made_prediction() -> None:
    y = torch.tensor([0, 0, 1, 1, 2, 2])
    pred = torch.tensor([0, 1, 1, 1, 2, 0])
    logits = torch.nn.functional.one_hot(pred, 3).float() * 5.0
    assert confusion(pred, y).tolist() == [[1, 1, 0], [0, 2, 0], [1, 0, 1]]  # row: truth, column: guess
    row = summarise(logits, y)
    assert row["accuracy"] == 4 / 6
    assert (row["recall_target"], row["recall_leave"], row["recall_intermediate"]) == (0.5, 1.0, 0.5)
    expected_loss = (
        -sum(
            math.log(math.exp(5.0 * (p == t)) / (math.exp(5.0) + 2.0))
            for p, t in zip(pred.tolist(), y.tolist())
        )
        / 6
    )
    assert abs(row["loss"] - expected_loss) < 1e-5


def test_recall_of_an_absent_class_is_nan() -> None:
    row = summarise(torch.tensor([[9.0, 0.0, 0.0]]), torch.tensor([0]))
    assert row["recall_target"] == 1.0 and math.isnan(row["recall_leave"])


def test_a_stack_of_seeds_is_summarised_as_each_seed_alone() -> None:
    """summarise_stack against summarise on each slice: equal floats, NaN where a class is absent."""
    g = torch.Generator().manual_seed(3)
    for n_seeds, nodes in [(1, 1), (3, 7), (10, 1000), (4, 333)]:
        logits = torch.randn(n_seeds, nodes, 3, generator=g) * 3
        y = torch.randint(0, 3, (n_seeds, nodes), generator=g)
        y[0] = 0  # seed 0 holds one class only: the other two recalls are NaN
        for got, k in zip(summarise_stack(logits, y), range(n_seeds), strict=True):
            alone = summarise(logits[k], y[k])
            assert got.keys() == alone.keys()
            assert all(got[m] == alone[m] or (math.isnan(got[m]) and math.isnan(alone[m])) for m in alone)
