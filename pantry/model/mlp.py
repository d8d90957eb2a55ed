"""The paper's fixed-size reference network: an MLP on the concatenated object features."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor, nn

from pantry.keys import N_CLASSES


class MLP(nn.Module):
    """Per-object action logits from one flat vector per scene of exactly ``n_objects``.

    With the defaults: Linear(30→50), ReLU, Linear(50→50), ReLU, Linear(50→15); the
    15 outputs are the 3 logits of each of the 5 objects, in node order.
    """

    def __init__(
        self,
        in_features: int = 6,  # start and goal position, (x, y, z) each
        hidden: int = 50,  # as wide as the GNN, as in the paper
        layers: int = 2,  # two hidden layers, mirroring the GNN's two convolutions
        n_classes: int = N_CLASSES,  # target, leave, intermediate
        n_objects: int = 5,  # the paper trains on scenes of 5 objects only
    ) -> None:
        super().__init__()
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers!r}")
        if n_objects < 1:
            raise ValueError(f"n_objects must be >= 1, got {n_objects!r}")
        self.in_features = in_features
        self.n_classes = n_classes
        self.n_objects = n_objects
        widths = [in_features * n_objects] + [hidden] * layers
        blocks: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:], strict=True):
            blocks += [nn.Linear(a, b), nn.ReLU()]
        blocks.append(nn.Linear(hidden, n_classes * n_objects))
        self.net = nn.Sequential(*blocks)

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        """Logits (N, n_classes) for node features x (N, F) of n_graphs scenes."""
        self._check_sizes(batch, n_graphs)
        flat = x.reshape(n_graphs, self.n_objects * self.in_features)  # (G, n*F)
        logits = self.net(flat)  # (G, n*C)
        return logits.view(n_graphs * self.n_objects, self.n_classes)  # (N, C)

    def frozen_numpy(self, n: int) -> Callable[[np.ndarray], np.ndarray]:
        """Logits (n, n_classes) float32 of one scene, float32 features x (n, F) in, numpy throughout.

        The planning loop's form of `forward` (see `GNN.frozen_numpy`): the same float32
        weights and algebra, equal to forward within float32 rounding, not bit for bit.
        """
        if n != self.n_objects:
            raise ValueError(f"mlp is built for exactly {self.n_objects} objects per scene, got {n}")
        layers = [
            (np.ascontiguousarray(m.weight.detach().numpy().T), m.bias.detach().numpy().copy())
            for m in self.net
            if isinstance(m, nn.Linear)
        ]

        def logits(x: np.ndarray) -> np.ndarray:
            h = x.reshape(1, n * self.in_features)  # (1, n*F)
            for k, (weight, bias) in enumerate(layers):
                h = h @ weight + bias
                if k < len(layers) - 1:
                    np.maximum(h, 0.0, out=h)  # ReLU
            return h.reshape(n, self.n_classes)  # (n, C)

        return logits

    def _check_sizes(self, batch: Tensor, n_graphs: int) -> None:
        sizes = torch.bincount(batch, minlength=n_graphs)  # (G,)
        wrong = sizes[sizes != self.n_objects]  # (k,)
        if wrong.numel():
            message = "mlp is built for exactly {} objects per scene, got a scene with {}"
            raise ValueError(message.format(self.n_objects, int(wrong[0])))
