"""A checkpoint's fields without torch: for readers that need its config, not its weights.

`torch.save` writes a zip archive whose `data.pkl` holds the payload; tensors in it
are rebuilt from storages by `torch._utils._rebuild_tensor_v2`. Here the pickle is
read with only the globals a pantry checkpoint uses allowed (as `torch.load` with
`weights_only=True` allows only its own list), every tensor standing in as a
`TensorStub`, so that the report, which reads each run's config and split sizes,
does not import torch (seconds of CPU) for them.
"""

from __future__ import annotations

import collections
import pickle
import zipfile
from pathlib import Path

from pantry import keys
from pantry.errors import PantryError
from pantry.outputs import read_manifest, verify_files

FORMAT = "pantry-checkpoint-1"


class TensorStub:
    """A tensor of a checkpoint read without torch: its shape only."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape


class _Storage:
    """A torch storage class named by the pickle (only its name is looked up)."""


def _rebuild_tensor(storage, offset, size, stride, *rest) -> TensorStub:
    return TensorStub(tuple(size))


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str):
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor
        if module == "torch" and name.endswith("Storage"):
            return _Storage
        raise pickle.UnpicklingError(f"global {module}.{name} is not allowed in a checkpoint")

    def persistent_load(self, pid):
        return _Storage  # the storage's bytes stay in the archive


def checkpoint_file(path: str | Path) -> Path:
    """The checkpoint file of `path` (a run folder or the file itself), which must exist."""
    path = Path(path)
    if path.is_dir():
        path = path / keys.CHECKPOINT_FILE
    if not path.is_file():
        raise PantryError(f"checkpoint {str(path)!r} does not exist")
    return path


def verified_checkpoint_file(path: str | Path) -> Path:
    """`checkpoint_file(path)`, checked against the sha256 its run's manifest records.

    A flipped byte anywhere, or a checkpoint rewritten by hand (NaN weights, another
    shape, another model), no longer matches: refused in one line before torch reads it.
    A checkpoint outside a finished run (a run in progress resuming) has no digest yet.
    """
    file = checkpoint_file(path)
    manifest = read_manifest(file.parent)
    if manifest is not None and file.name in manifest.files:
        verify_files(file.parent, manifest, [file.name], what=f"run {str(file.parent)!r}")
    return file


def not_a_checkpoint(path: Path, err: Exception) -> PantryError:
    """The one-line error for a file that could not be read as a checkpoint at all."""
    first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return PantryError(f"{str(path)!r} is not a pantry checkpoint: {first}")


def checked_payload(path: Path, payload: object, tensor_type: type) -> dict:
    """`payload` if it is a pantry checkpoint's (format, a training config, weights of
    `tensor_type`), else a one-line PantryError naming `path`."""
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise PantryError(f"{str(path)!r} is not a pantry checkpoint (format {FORMAT!r} expected)")
    config = payload.get("config")
    if not isinstance(config, dict) or not isinstance(config.get("model"), dict):
        raise PantryError(f"checkpoint {str(path)!r} holds no training config")
    weights = payload.get("model")
    if not isinstance(weights, dict) or not all(isinstance(t, tensor_type) for t in weights.values()):
        raise PantryError(f"checkpoint {str(path)!r} holds no model weights")
    return payload


def read_checkpoint_info(path: str | Path) -> dict:
    """The payload of the checkpoint at `path` (a run folder or the file), tensors as
    `TensorStub`s; PantryError with one line for anything that is not a pantry checkpoint,
    with the checks `pantry.train.checkpoint.load_checkpoint` makes of a payload."""
    path = verified_checkpoint_file(path)
    try:
        with zipfile.ZipFile(path) as archive:
            names = [n for n in archive.namelist() if n.endswith("/data.pkl") and n.count("/") == 1]
            if len(names) != 1:
                raise ValueError("no torch archive")
            payload = _Unpickler(archive.open(names[0])).load()
    except Exception as err:  # zipfile and pickle raise many types on a foreign file
        raise not_a_checkpoint(path, err) from None
    return checked_payload(path, payload, TensorStub)
