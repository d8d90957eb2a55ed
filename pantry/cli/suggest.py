"""Config mistakes explained: the options of a group, the nearest key, in one line.

`model=gcn` names the group's options and the nearest one; `epoch=3` (a key the
stage's config lacks) suggests `epochs`, found among the keys that completion
offers at that level (pantry.cli.fast's snapshot of the stage).
"""

from __future__ import annotations

import difflib
import re

from hydra.errors import MissingConfigException

UNKNOWN_KEY = re.compile(r"Could not override '([^']+)'.*Key '([^']+)' (?:not in|is not in struct)")


def _nearest(word: str, choices: list[str]) -> str:
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def missing_option(err: BaseException) -> str | None:
    """`group=option` naming no config file: the line that lists the group's options."""
    while err is not None:
        if isinstance(err, MissingConfigException) and err.options and err.missing_cfg_file:
            group, _, option = err.missing_cfg_file.rpartition("/")
            options = sorted(err.options)
            return (
                f"{group}={option}: no such option{_nearest(option, options)} ({group}: {', '.join(options)})"
            )
        err = err.__cause__ or err.__context__
    return None


def unknown_key(line: str, stage: str) -> str | None:
    """A key the stage's config does not have: the line with the nearest key at its level."""
    match = UNKNOWN_KEY.search(line)
    if match is None:
        return None
    full = match.group(1)
    parent, _, key = full.rpartition(".")
    try:
        from pantry.cli.fast import load_snapshot
        from pantry.cli.main import STAGES
        from pantry.paths import find_config_dir

        node = load_snapshot(stage, find_config_dir(), STAGES[stage][1])["config"]
    except Exception:  # no snapshot (a stage name pantry does not know): the plain message
        return None
    for part in parent.split(".") if parent else []:
        node = node.get("children", {}).get(part, {})
    keys = sorted(
        k for k in node.get("children", {}) if parent or k != "hydra"
    )  # Hydra's own: not the stage's
    if not keys:
        return None
    near = difflib.get_close_matches(key, keys, n=1, cutoff=0.6)
    hint = f"; did you mean {(parent + '.' if parent else '') + near[0]!r}?" if near else ""
    return f"unknown key {full!r}{hint} ({parent or stage} keys: {', '.join(keys)})"
