"""Write single files so that a killed run never leaves one half-written.

Each file is written under a temporary name in its own folder and renamed into
place; a rename within one file system is atomic. Whole output folders are
committed by `pantry.outputs`.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from pantry.errors import PantryError

PARTIAL_TAG = ".partial-"


def _prepare_parent(path: Path, what: str) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PantryError(f"cannot create {what} {str(path)!r}: {err.strerror or err}") from None
    if not os.access(path.parent, os.W_OK):
        raise PantryError(f"cannot write {what} {str(path)!r}: folder {str(path.parent)!r} is not writable")


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` via a temporary file and a rename."""
    path = Path(path)
    _prepare_parent(path, "file")
    tmp = path.with_name(f".{path.name}{PARTIAL_TAG}{os.getpid()}")
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise PantryError(f"cannot write file {str(path)!r}: {err.strerror or err}") from None
    return path


def write_text(path: str | Path, text: str) -> Path:
    return write_bytes(path, text.encode())


@contextlib.contextmanager
def temporary_path(path: str | Path) -> Iterator[Path]:
    """A temporary file name beside `path` that is renamed onto `path` on success."""
    path = Path(path)
    _prepare_parent(path, "file")
    tmp = path.with_name(f".{path.name}{PARTIAL_TAG}{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
