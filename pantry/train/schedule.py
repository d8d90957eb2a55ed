"""Training for generalisation: learning-rate schedules, class weights, early stopping and the
best checkpoint by validation accuracy.

Everything here is a function of the epoch and of what the run has scored so far, so a
resumed run continues exactly as an uninterrupted one (the selection's state travels in
the checkpoint).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch

from pantry.keys import N_CLASSES

SCHEDULES = ("constant", "cosine", "onecycle")
ONECYCLE_WARMUP = 0.1  # one-cycle: the first 10 % of the epochs warm up linearly from lr / 10


def lr_at(schedule: str, lr: float, epoch: int, epochs: int) -> float:
    """The learning rate of epoch `epoch` (1-based) of `epochs`.

    constant: `lr`. cosine: from `lr` down a half cosine to `lr / 100` at the last epoch.
    onecycle: a linear warm-up from `lr / 10` to `lr` over the first tenth of the epochs,
    then the cosine down to `lr / 100`.
    """
    if schedule == "constant" or epochs <= 1:
        return lr
    floor = lr / 100
    warm = max(1, round(ONECYCLE_WARMUP * epochs)) if schedule == "onecycle" else 0
    if epoch <= warm:
        return lr / 10 + (lr - lr / 10) * epoch / warm
    progress = (epoch - 1 - warm) / max(1, epochs - 1 - warm)  # 0 at the first epoch after warm-up
    return floor + (lr - floor) * 0.5 * (1 + math.cos(math.pi * min(1.0, progress)))


def set_lr(optimiser: torch.optim.Optimizer, lr: float) -> None:
    for group in optimiser.param_groups:
        group["lr"] = lr


def class_weights(y: torch.Tensor) -> torch.Tensor:
    """Inverse-frequency weights (C,) over the training labels, scaled to mean 1 over the
    classes present, so rare `target` and `intermediate` count as much as `leave` in the loss;
    a class absent from `y` gets weight 0."""
    counts = torch.bincount(y, minlength=N_CLASSES).double()
    weights = torch.where(counts > 0, counts.sum() / (N_CLASSES * counts.clamp(min=1)), 0.0)
    present = counts > 0
    return (weights / weights[present].mean()).float()


@dataclass
class Selection:
    """The best epoch by validation accuracy so far, its weights, and whether to stop.

    `patience` > 0: stop when that many epochs pass without a better validation accuracy.
    Ties keep the earlier epoch (fewer epochs, the same score).
    """

    patience: int = 0
    best_accuracy: float = -1.0
    best_epoch: int = 0
    best_model: dict | None = None
    stale: int = 0

    def update(self, epoch: int, val_accuracy: float, weights: dict[str, torch.Tensor]) -> None:
        """Record epoch `epoch`'s validation accuracy; `weights` (a state dict) are copied
        when it is the best so far."""
        if val_accuracy > self.best_accuracy:
            self.best_accuracy, self.best_epoch, self.stale = val_accuracy, epoch, 0
            self.best_model = copy.deepcopy(weights)
        else:
            self.stale += 1

    @property
    def should_stop(self) -> bool:
        return self.patience > 0 and self.stale >= self.patience

    def state(self) -> dict:
        """For the checkpoint: plain containers and tensors only."""
        return {
            "best_accuracy": self.best_accuracy,
            "best_epoch": self.best_epoch,
            "best_model": self.best_model,
            "stale": self.stale,
        }

    def load(self, state: dict) -> None:
        self.best_accuracy = float(state["best_accuracy"])
        self.best_epoch = int(state["best_epoch"])
        self.best_model = state["best_model"]
        self.stale = int(state["stale"])
