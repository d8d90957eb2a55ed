"""A trained run as a rollout needs it: the network, its inputs, and the world it learnt from."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from pantry import keys
from pantry.config import ExpertConfig, ModelConfig, WorldConfig
from pantry.dataset import read_info
from pantry.errors import PantryError
from pantry.outputs import read_output
from pantry.paths import resolve_recorded
from pantry.train.checkpoint import checkpoint_sha256, load_checkpoint, model_from_checkpoint


@dataclass
class TrainedRun:
    """What a rollout takes from a `pantry train` output folder."""

    path: Path
    model: torch.nn.Module
    model_config: ModelConfig
    checkpoint_sha256: str
    data: list[str]  # the training datasets as the run recorded them

    def world(self) -> tuple[WorldConfig, ExpertConfig]:
        """The table, catalog and expert of the run's first training dataset (its info.json)."""
        recorded = self.data[0]
        path = resolve_recorded(recorded, self.path)
        try:
            generator = read_info(path)["config"]
            return WorldConfig(**generator["world"]), ExpertConfig(**generator["expert"])
        except PantryError as err:
            raise PantryError(
                f"cannot take the world from run {str(self.path)!r}'s training data ({err}); "
                "pass world_from_run=false to use the world/expert config groups"
            ) from None
        except (KeyError, TypeError, ValueError) as err:
            raise PantryError(f"{str(path)!r}: info.json holds no usable generator config ({err})") from None


def load_run(run: str | Path) -> TrainedRun:
    """The trained run in folder `run`; one-line PantryError for anything that is not one."""
    path, _ = read_output(run, "train", what="run")
    payload = load_checkpoint(path)
    config = payload.get("config")
    if not isinstance(config, dict) or not isinstance(config.get("model"), dict):
        raise PantryError(f"{str(path / keys.CHECKPOINT_FILE)!r} holds no training config")
    model = model_from_checkpoint(payload)  # one line for an unknown model, bad shapes, NaN weights
    model_config = ModelConfig(**config["model"])
    data = config.get("data") or []
    data = [data] if isinstance(data, str) else [str(d) for d in data]
    if not data:
        raise PantryError(f"{str(path / keys.CHECKPOINT_FILE)!r} names no training dataset")
    digest = checkpoint_sha256(path)
    return TrainedRun(path, model, model_config, digest, data)
