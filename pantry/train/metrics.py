"""Loss, accuracy, per-class recall and confusion counts of a model on a set of graphs."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from pantry import keys
from pantry.keys import N_CLASSES


def confusion(pred: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(C, C) counts: row = true label, column = predicted label."""
    return torch.bincount(y * N_CLASSES + pred, minlength=N_CLASSES * N_CLASSES).reshape(N_CLASSES, N_CLASSES)


def summarise(logits: torch.Tensor, y: torch.Tensor) -> dict[str, float]:
    """loss, accuracy and recall_<class> (NaN for a class absent from `y`)."""
    pred = logits.argmax(dim=1)
    counts = confusion(pred, y)
    support = counts.sum(dim=1)
    row = {keys.LOSS: float(F.cross_entropy(logits, y)), keys.ACCURACY: float((pred == y).double().mean())}
    for c, name in enumerate(keys.RECALL):
        row[name] = int(counts[c, c]) / int(support[c]) if support[c] > 0 else float("nan")
    return row


@torch.no_grad()
def predict(model: torch.nn.Module, x: torch.Tensor, batch: torch.Tensor, n_graphs: int) -> torch.Tensor:
    model.eval()
    return model(x, batch, n_graphs)  # (N, C)
