"""Accuracy, per-class recall and the confusion matrix of a hand-made prediction."""

from __future__ import annotations

import math

import torch

from pantry.train.metrics import confusion, summarise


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
