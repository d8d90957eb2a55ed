"""`pantry <stage> --help` and TAB completion without Hydra on the common path.

Importing Hydra costs about 0.3 s of CPU and composing a stage's config as much again,
while a TAB press should answer at once. Neither answer depends on anything but the
config files, pantry's schemas and the installed Hydra plugins, so the first call of a
stage composes with Hydra and keeps a snapshot (the help text, the config group tree,
the composed config's keys and values) in a cache file keyed on those inputs' stamps;
later calls read it with the standard library alone. A completion whose earlier words
select a config group (`model=mlp ...`), add or delete keys, or carry flags other than
`-m` is answered by Hydra itself, as is anything this module cannot read.

This module imports nothing beyond the standard library at its top.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

import pantry

SNAPSHOT_VERSION = 1


def cache_dir() -> Path:
    """$PANTRY_CACHE_DIR, else $XDG_CACHE_HOME/pantry, else ~/.cache/pantry."""
    explicit = os.environ.get("PANTRY_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pantry"


def _stamps(config_dir: Path) -> list:
    """(path, mtime_ns, size) of everything a snapshot depends on."""
    files = [p for p in sorted(config_dir.rglob("*")) if p.is_file()]
    files.append(Path(__file__).with_name("stage_help.py"))
    files.append(Path(pantry.__file__).with_name("config.py"))  # the typed schemas
    stamps = []
    for path in files:
        st = path.stat()
        stamps.append([str(path), st.st_mtime_ns, st.st_size])
    for entry in sys.path:  # installed Hydra plugins add options (hydra/launcher=ray)
        plugins = Path(entry or ".") / "hydra_plugins"
        if plugins.is_dir():
            stamps.append([str(plugins), sorted(os.listdir(plugins))])
    return stamps


def fingerprint(config_dir: Path) -> str:
    payload = json.dumps([SNAPSHOT_VERSION, pantry.__version__, sys.version, _stamps(config_dir)])
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


def _snapshot_path(stage: str, config_dir: Path) -> Path:
    return cache_dir() / f"{stage}-{fingerprint(config_dir)}.json"


def load_snapshot(stage: str, config_dir: Path, summary: str) -> dict:
    """The stage's snapshot: from the cache when current, else built with Hydra and kept."""
    path = _snapshot_path(stage, config_dir)
    try:
        snapshot = json.loads(path.read_text())
        if snapshot.get("summary") == summary:
            return snapshot
    except (OSError, ValueError):
        pass
    from pantry.cli.snapshot import build_snapshot  # Hydra: the slow path, once per change

    snapshot = build_snapshot(stage, config_dir, summary)
    _store(path, snapshot)
    return snapshot


def _store(path: Path, snapshot: dict) -> None:
    """Write atomically (a temporary name, then rename); a cache that cannot be written is skipped."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        for old in path.parent.glob(f"{path.name.rsplit('-', 1)[0]}-*.json"):
            if old != path:
                old.unlink(missing_ok=True)  # snapshots of configs that changed since
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(snapshot))
        os.replace(tmp, path)
    except OSError:
        pass


# ---- completion over a snapshot: Hydra's CompletionPlugin._query, on plain data ----


def _file_word(word: str) -> tuple[str, str] | None:
    """(key=, path) when the value after the last '=' looks like a path (Hydra's rule)."""
    last = word.rfind("=")
    if last == -1:
        return None
    key_eq, value = word[: last + 1], word[last + 1 :]
    if value and value.lower().startswith((".", "/", "\\", "./", ".\\")):
        return key_eq, value
    return None


def _complete_files(word: str) -> list[str]:
    if os.path.isdir(word):
        dirname, files, prefix = word, os.listdir(word), ""
    else:
        dirname = os.path.dirname(word)
        files = os.listdir(dirname) if os.path.isdir(dirname) else []
        prefix = os.path.basename(word)
    return [os.path.join(dirname, f) for f in files if f.startswith(prefix)]


def _select(tree: object, key: str) -> object:
    node = tree
    for part in key.split(".") if key else []:
        if isinstance(node, dict) and "children" in node:
            node = node["children"].get(part)
        else:
            return None
        if node is None:
            return None
    return node


def _matches(node: object, word: str) -> list[str]:
    """Hydra's CompletionPlugin._get_matches: nodes are {"children": {...}} or {"value": str|None}."""
    if not isinstance(node, dict) or "children" not in node:
        return []
    if word.endswith((".", "=")):
        target = _select(node, word[:-1])
        if target is None:
            return []
        if "children" in target:
            return [f"{word}{m}" for m in _matches(target, "")]
        value = target.get("value")
        return [] if value is None else [f"{word}{value}"]
    last_dot = word.rfind(".")
    if last_dot != -1:
        base, partial = word[:last_dot], word[last_dot + 1 :]
        return [f"{base}.{m}" for m in _matches(_select(node, base), partial)]
    return [
        f"{k}." if "children" in child else f"{k}="
        for k, child in node["children"].items()
        if k.startswith(word)
    ]


def _group_matches(word: str, groups: dict[str, list[list[str]]]) -> tuple[list[str], bool]:
    """Hydra's CompletionPlugin._query_config_groups over the snapshot's group tree."""
    prefix = ""
    if word[:1] in ("+", "~"):
        prefix, word = word[0], word[1:]
    deleting = prefix == "~"
    if "=" in word:
        parent = word[: word.rfind("=")]
        options = groups.get(parent, [[], []])[0]
        found = [f"{parent}={o}" if parent else o for o in options]
        # Hydra takes a group with options as the whole answer, and a key (seed=) to the config
        return [prefix + f for f in found if f.startswith(word)], bool(options)
    parent = word[: word.rfind("/")] if "/" in word else ""
    out = []
    for sub in groups.get(parent, [[], []])[1]:
        name = f"{parent}/{sub}" if parent else sub
        if name.startswith(word):
            files, dirs = groups.get(name, [[], []])
            if not dirs and files and not deleting:
                name += "="
            elif dirs and not files:
                name += "/"
            out.append(prefix + name)
    return out, False


def needs_hydra(words: list[str], groups: dict) -> bool:
    """True when the words before the one being completed change what Hydra would compose."""
    for w in words:
        if w.startswith(("+", "~", "-")):  # additions, deletions, flags (-m composes a multirun)
            return True
        if "=" in w and w.split("=", 1)[0] in groups:
            return True  # a group selection: another config to compose
    return False


def complete(line: str, snapshot: dict) -> list[str] | None:
    """The completions of `line` (the words after `pantry`, from the stage on), or None when
    only Hydra can answer it exactly."""
    words = line.split()[1:]  # the stage's own words
    new_word = line == "" or line.endswith(" ")
    overrides = [w for w in words if not w.startswith("-")]
    if needs_hydra(words[:-1] if not new_word else words, snapshot["groups"]):
        return None
    word = "" if new_word or not overrides else overrides[-1]
    file_word = _file_word(word)
    if file_word is not None:
        key_eq, path = file_word
        return sorted(key_eq + f for f in _complete_files(path))
    groups, exact = _group_matches(word, snapshot["groups"])
    config = [] if exact else _matches(snapshot["config"], word)
    return sorted(set(groups + config))
