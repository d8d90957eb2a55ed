"""Checkpoints: the weights, the resolved config and the data fingerprint, in one file.

Saved with plain containers and tensors only, so `torch.load(weights_only=True)`
reads them without executing anything.
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import torch

from pantry import __version__
from pantry.atomic import write_bytes
from pantry.config import ModelConfig
from pantry.errors import PantryError
from pantry.model import build_model
from pantry.model.custom import build_custom
from pantry.train.checkpoint_info import FORMAT, checked_payload, not_a_checkpoint, verified_checkpoint_file
from pantry.train.state import checkpoint_sha256  # noqa: F401 (re-exported)


def model_from_config(cfg: ModelConfig) -> torch.nn.Module:
    if cfg._target_:  # the user's own network (pantry/model/custom.py)
        return build_custom(cfg._target_, cfg.args, cfg.in_features)
    specific = {
        "mlp": {"n_objects": cfg.n_objects},
        "relational": {"aggr": cfg.aggr, "residual": cfg.residual, "norm": cfg.norm},
        "attention": {"heads": cfg.heads},
        "geometric": {"aggr": cfg.aggr, "clearance": cfg.clearance},
        "learned": {
            "reach": cfg.reach,
            "edge_clip": cfg.edge_clip,
            "pair_low": cfg.pair_low,
            "pair_high": cfg.pair_high,
        },
    }.get(cfg.name, {"aggr": cfg.aggr})
    return build_model(
        cfg.name, in_features=cfg.in_features, hidden=cfg.hidden, layers=cfg.layers, **specific
    )


def save_checkpoint(path: str | Path, payload: dict) -> None:
    """Write `payload` (state dicts, config dict, fingerprints, ...) atomically."""
    buffer = io.BytesIO()
    torch.save({"format": FORMAT, "pantry_version": __version__, **payload}, buffer)
    write_bytes(path, buffer.getvalue())


def load_checkpoint(path: str | Path) -> dict:
    """The checkpoint at `path`; PantryError with one line for anything that is not one,
    or one that changed since its run was committed (its manifest's sha256)."""
    path = verified_checkpoint_file(path)
    try:
        with warnings.catch_warnings():  # torch warns about foreign pickles: the error below says it
            warnings.simplefilter("ignore")
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch.load raises many types for a foreign file (struct.error, ...)
        raise not_a_checkpoint(path, err) from None
    return checked_payload(path, payload, torch.Tensor)


def model_from_checkpoint(payload: dict, expected: ModelConfig | None = None) -> torch.nn.Module:
    """Rebuild the checkpoint's network and load its weights.

    With `expected`, refuse a checkpoint of a different model (name or shape).
    Every failure is one line: an unknown model, weights of other shapes, NaN weights.
    """
    try:
        cfg = ModelConfig(**payload["config"]["model"])
    except (TypeError, ValueError, KeyError) as err:
        raise PantryError(f"checkpoint holds an unusable model config: {str(err).splitlines()[0]}") from None
    for name, tensor in payload["model"].items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise PantryError(
                f"checkpoint weights {name!r} are not finite (NaN or inf): the run diverged; "
                "retrain it (a smaller lr)"
            )
    if expected is not None and cfg != expected:
        raise PantryError(
            f"checkpoint holds model {cfg.name} (hidden={cfg.hidden}, layers={cfg.layers}), "
            f"not the configured {expected.name} (hidden={expected.hidden}, layers={expected.layers})"
        )
    model = model_from_config(cfg)
    try:
        model.load_state_dict(payload["model"])
    except (RuntimeError, ValueError) as err:
        raise PantryError(
            f"checkpoint weights do not fit model {cfg.name}: {str(err).splitlines()[0]}"
        ) from None
    return model
