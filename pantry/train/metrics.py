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


def summarise_stack(logits: torch.Tensor, y: torch.Tensor) -> list[dict[str, float]]:
    """`summarise(logits[k], y[k])` for every seed k of logits (S, N, C) and labels (S, N), the
    same numbers, with the argmax, confusion counts and accuracy of all seeds in one op each."""
    n_seeds = logits.shape[0]
    pred = logits.argmax(dim=2)  # (S, N)
    codes = (torch.arange(n_seeds).unsqueeze(1) * N_CLASSES + y) * N_CLASSES + pred
    counts = torch.bincount(codes.flatten(), minlength=n_seeds * N_CLASSES * N_CLASSES)
    counts = counts.reshape(n_seeds, N_CLASSES, N_CLASSES).tolist()  # [seed][true][predicted]
    accuracy = (pred == y).double().mean(dim=1).tolist()
    rows = []
    for k in range(n_seeds):
        row = {keys.LOSS: float(F.cross_entropy(logits[k], y[k])), keys.ACCURACY: accuracy[k]}
        for c, name in enumerate(keys.RECALL):
            support = sum(counts[k][c])
            row[name] = counts[k][c][c] / support if support > 0 else float("nan")
        rows.append(row)
    return rows


@torch.no_grad()
def predict(model: torch.nn.Module, x: torch.Tensor, batch: torch.Tensor, n_graphs: int) -> torch.Tensor:
    model.eval()
    return model(x, batch, n_graphs)  # (N, C)
