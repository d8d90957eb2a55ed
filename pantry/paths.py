"""Where a path that an earlier stage recorded lies now.

Stages record paths as typed, relative to wherever they ran (`datasets/n5_s0`,
`runs/gnn_s0`); a later stage may run elsewhere, e.g. on a sweep folder below
that place. One rule for every reader: the path as given, else below `near` or
one of its ancestors.
"""

from __future__ import annotations

import os
from pathlib import Path

import pantry
from pantry.errors import PantryError

CONFIG_DIR_ENV = "PANTRY_CONFIG_DIR"


def find_config_dir() -> Path:
    """The `conf/` folder: $PANTRY_CONFIG_DIR, else the checkout pantry runs from, else above cwd.

    Here, beside no Hydra or OmegaConf import, so that help and completion start quickly."""
    if os.environ.get(CONFIG_DIR_ENV):
        path = Path(os.environ[CONFIG_DIR_ENV]).resolve()
        if not (path / "generate.yaml").is_file():
            raise PantryError(
                f"{CONFIG_DIR_ENV}={str(path)!r} is not a pantry conf folder (no generate.yaml)"
            )
        return path
    candidates = [Path(pantry.__file__).resolve().parent.parent / "conf"]
    cwd = Path.cwd().resolve()
    candidates += [parent / "conf" for parent in (cwd, *cwd.parents)]
    for path in candidates:
        if (path / "generate.yaml").is_file():
            return path
    raise PantryError(f"cannot find pantry's conf/ folder: run inside the checkout or set {CONFIG_DIR_ENV}")


def resolve_recorded(path: str | Path, near: Path) -> Path:
    """`path` if it exists (or is absolute), else the first `base / path` that exists for
    base in `near` and its ancestors; `path` unchanged when none does (the reader names it)."""
    given = Path(path)
    if given.is_absolute() or given.exists():
        return given
    for base in (near, *near.resolve().parents):
        if (base / given).exists():
            return base / given
    return given


def run_datasets(run: Path, recorded: list[str], entries: list[dict] | None) -> list[str]:
    """A run's training datasets, found from wherever a later stage runs.

    Each as the run's config names it when that exists from here; else the absolute
    path the run recorded when it trained (its manifest's `data` entries, `resolved`);
    else below the run folder's ancestors (`resolve_recorded`).
    """
    absolute = {e.get("path"): e.get("resolved") for e in entries or [] if isinstance(e, dict)}
    found = []
    for path in recorded:
        given = Path(path)
        if not given.exists() and absolute.get(path) and Path(absolute[path]).exists():
            found.append(str(absolute[path]))
        else:
            found.append(str(resolve_recorded(path, run)))
    return found
