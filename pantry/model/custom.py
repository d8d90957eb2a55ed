"""Your own network in pantry's pipeline: `model._target_=my_package.MyNet` (Hydra instantiate).

Any `nn.Module` whose forward is pantry's

    forward(x: (N, F) float32, batch: (N,) int64, n_graphs: int) -> (N, 3) logits

trains, evaluates, rolls out and reports like the built-in networks. `F` is 6 (pos,
goal) or 9 with `model.include_sizes=true` (box sizes appended); the 3 classes are
`keys.LABEL_NAMES` in order. A PyTorch Geometric style model, whose forward is
`forward(x, edge_index, batch)`, is wrapped in :class:`FromPyG`, which hands it the
edges `pantry.dataset.to_pyg` gives each state (the complete graph without self loops).

The constructor gets `model.args` as keyword arguments, and `in_features` and
`n_classes` when it names them (or takes `**kwargs`) and `model.args` does not set them.
"""

from __future__ import annotations

import importlib
import inspect

import torch
from torch import Tensor, nn

from pantry import keys
from pantry.dataset.pyg import complete_edge_index
from pantry.errors import PantryError

N_CLASSES = len(keys.LABEL_NAMES)


def complete_batch_edges(batch: Tensor) -> Tensor:
    """(2, E) int64: each scene's complete graph without self loops, in `to_pyg`'s order,
    offset by the scene's first node (what a PyG DataLoader batch of `to_pyg` graphs holds).

    `batch` (N,) must be sorted (scenes one after another), as pantry's batches are.
    """
    counts = torch.bincount(batch).tolist()
    parts, start = [], 0
    cache: dict[int, Tensor] = {}
    for n in counts:
        if n not in cache:
            cache[n] = torch.from_numpy(complete_edge_index(n))
        parts.append(cache[n] + start)
        start += n
    if not parts:
        return torch.zeros((2, 0), dtype=torch.int64)
    return torch.cat(parts, dim=1)


class FromPyG(nn.Module):
    """Pantry's forward around a PyG-style `net(x, edge_index, batch) -> (N, C)`."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: Tensor, batch: Tensor, n_graphs: int) -> Tensor:
        return self.net(x, complete_batch_edges(batch), batch)


def takes_edge_index(module: nn.Module) -> bool:
    """True for a PyG-style network: its forward names an `edge_index` argument."""
    return "edge_index" in inspect.signature(module.forward).parameters


def _accepts(cls: type, name: str) -> bool:
    try:
        params = inspect.signature(cls).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def resolve_target(target: str) -> type:
    """The class `target` ("package.module.Class") names; PantryError in one line if none."""
    module_name, _, attr = target.rpartition(".")
    if not module_name:
        raise PantryError(f"model._target_={target!r}: expected package.module.ClassName")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise PantryError(
            f"model._target_={target!r}: cannot import {module_name!r} ({err}); "
            "is it installed or on PYTHONPATH?"
        ) from None
    cls = getattr(module, attr, None)
    if cls is None:
        raise PantryError(f"model._target_={target!r}: module {module_name!r} has no {attr!r}")
    return cls


def build_custom(target: str, args: dict, in_features: int) -> nn.Module:
    """The user's network named by `target`, built with `args`, wrapped for PyG when it needs it.

    Checked on a two-scene batch before any training: it must return (N, 3) floats.
    """
    from hydra.utils import instantiate

    cls = resolve_target(target)
    kwargs = dict(args)
    for name, value in (("in_features", in_features), ("n_classes", N_CLASSES)):
        if name not in kwargs and _accepts(cls, name):
            kwargs[name] = value
    try:
        net = instantiate({"_target_": target, **kwargs}, _convert_="all")
    except Exception as err:  # a user constructor may raise anything: one line, naming it
        cause = err.__cause__ or err
        raise PantryError(
            f"model._target_={target}: building it failed: {str(cause).splitlines()[0]}"
        ) from None
    if not isinstance(net, nn.Module):
        raise PantryError(f"model._target_={target} built a {type(net).__name__}, not a torch.nn.Module")
    model = FromPyG(net) if takes_edge_index(net) else net
    _probe(model, target, in_features)
    return model


def _probe(model: nn.Module, target: str, in_features: int) -> None:
    """Run the network on two scenes of 2 and 3 objects; refuse what does not give (5, 3) logits."""
    x = torch.zeros(5, in_features)
    batch = torch.tensor([0, 0, 1, 1, 1])
    try:
        with torch.no_grad():
            out = model(x, batch, 2)
    except Exception as err:
        raise PantryError(
            f"model._target_={target}: forward(x (5, {in_features}), batch (5,), n_graphs=2) failed: "
            f"{str(err).splitlines()[0] if str(err) else type(err).__name__}"
        ) from None
    if not isinstance(out, Tensor) or tuple(out.shape) != (5, N_CLASSES) or not out.is_floating_point():
        got = tuple(out.shape) if isinstance(out, Tensor) else type(out).__name__
        raise PantryError(
            f"model._target_={target}: forward must return (N, {N_CLASSES}) float logits "
            f"(N nodes, classes {', '.join(keys.LABEL_NAMES)}), got {got}"
        )
