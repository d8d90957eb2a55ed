"""Where a path that an earlier stage recorded lies now.

Stages record paths as typed, relative to wherever they ran (`datasets/n5_s0`,
`runs/gnn_s0`); a later stage may run elsewhere, e.g. on a sweep folder below
that place. One rule for every reader: the path as given, else below `near` or
one of its ancestors.
"""

from __future__ import annotations

from pathlib import Path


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
