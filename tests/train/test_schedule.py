"""Training for generalisation: schedules, class weights, early stopping, the best checkpoint."""

from __future__ import annotations

import pytest
import torch

from pantry.train.schedule import class_weights, lr_at


def test_cosine_and_onecycle_by_hand() -> None:
    lr = 1e-2
    assert [lr_at("constant", lr, e, 10) for e in (1, 5, 10)] == [lr] * 3
    assert lr_at("cosine", lr, 1, 11) == pytest.approx(lr)
    assert lr_at("cosine", lr, 6, 11) == pytest.approx(lr / 100 + (lr - lr / 100) / 2)  # half-way
    assert lr_at("cosine", lr, 11, 11) == pytest.approx(lr / 100)
    # onecycle over 20 epochs: 2 warm-up epochs from lr/10, then the cosine from lr down over 18
    assert lr_at("onecycle", lr, 1, 20) == pytest.approx(lr / 10 + 0.9 * lr / 2)
    assert lr_at("onecycle", lr, 2, 20) == pytest.approx(lr)
    assert lr_at("onecycle", lr, 3, 20) == pytest.approx(lr)
    assert lr_at("onecycle", lr, 20, 20) == pytest.approx(lr / 100)
    rates = [lr_at("cosine", lr, e, 30) for e in range(1, 31)]
    assert all(a >= b for a, b in zip(rates, rates[1:]))


def test_class_weights_by_hand() -> None:
    y = torch.tensor([1] * 6 + [0] * 2 + [2] * 1)  # counts 2, 6, 1 of 9
    raw = [9 / (3 * 2), 9 / (3 * 6), 9 / (3 * 1)]
    expected = [w / (sum(raw) / 3) for w in raw]
    assert class_weights(y).tolist() == pytest.approx(expected)
    absent = class_weights(torch.tensor([1, 1, 0]))
    assert absent[2] == 0 and absent[:2].mean() == pytest.approx(1.0)
