"""Write files and folders so that a killed run never leaves something that looks complete.

Everything is written under a temporary name in the destination's own folder and
renamed into place at the end; a rename within one file system is atomic.
"""

from __future__ import annotations

import contextlib
import os
import shutil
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


def remove_stale_partials(path: Path) -> None:
    """Delete leftovers of killed runs that wrote to `path` (`.<name>.partial-<pid>`)."""
    if not path.parent.is_dir():
        return
    for leftover in path.parent.glob(f".{path.name}{PARTIAL_TAG}*"):
        pid = leftover.name.rsplit("-", 1)[-1]
        if pid.isdigit() and int(pid) != os.getpid() and _alive(int(pid)):
            continue  # another live run is writing it
        shutil.rmtree(leftover, ignore_errors=True) if leftover.is_dir() else leftover.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def atomic_folder(path: str | Path) -> Iterator[Path]:
    """Yield an empty temporary folder that replaces `path` when the block succeeds.

    If the block raises (or the process dies) nothing exists at `path` that was
    not there before; an older folder at `path` is swapped out only at the end.
    """
    path = Path(path)
    _prepare_parent(path, "folder")
    remove_stale_partials(path)
    tmp = path.with_name(f".{path.name}{PARTIAL_TAG}{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir()
    except OSError as err:
        raise PantryError(f"cannot create folder {str(path)!r}: {err.strerror or err}") from None
    try:
        yield tmp
        old = path.with_name(f".{path.name}.old-{os.getpid()}")
        if path.exists():
            os.replace(path, old)
        os.replace(tmp, path)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
