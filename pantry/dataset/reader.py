"""Read pantry datasets back as validated Arrow tables (no torch: keeps `pantry generate` quick)."""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pantry import keys
from pantry.dataset.schema import GRAPHS_SCHEMA, NODES_SCHEMA
from pantry.errors import PantryError
from pantry.outputs import existing_folder, read_manifest

_WARNED_LEGACY: set[str] = set()
TABLES = (keys.NODES_DIR, keys.GRAPHS_DIR)


def layout_version(folder: str | Path) -> int | None:
    """Which layout `folder` has: 3 (a folder per table), 2 or 1 (keys.OLD_LAYOUTS), None if none.

    Told by where the files are, before any is read: info.json in meta/ and a table in
    data/ as one file (2), or info.json and a table at the top (1).
    """
    folder = Path(folder)
    if (folder / keys.INFO_FILE).is_file():
        old = keys.OLD_LAYOUTS[2]
        if not any((folder / d).is_dir() for d in TABLES) and any((folder / f).is_file() for f in old[:2]):
            return 2
        return 3  # the reader names what is missing
    old = keys.OLD_LAYOUTS[1]
    if (folder / old[2]).is_file() and any((folder / f).is_file() for f in old[:2]):
        return 1
    return None


def convert_hint(path: str | Path) -> str:
    """The command that rewrites an old-layout dataset at `path` in the current layout, in place."""
    return f"pantry merge shards=[{path}] out={path} overwrite=true"


def _old_layout(path: str | Path, version: int) -> PantryError:
    nodes, graphs, _ = keys.OLD_LAYOUTS[version]
    return PantryError(
        f"dataset {str(path)!r} has the schema-{version} layout ({nodes} beside {graphs}, which "
        f"other tools read as one mixed table); convert it in place with `{convert_hint(path)}`"
    )


def dataset_folder(path: str | Path, old_layout: bool = False) -> Path:
    """The folder holding the whole dataset `path` names (pantry.outputs.locate), checked.

    A folder in an older layout is refused with the command that converts it, unless
    `old_layout` (the converter itself, `pantry merge`).
    """
    path = Path(path)
    where = existing_folder(path, "dataset")
    manifest = read_manifest(where)
    if manifest is not None and manifest.stage != "generate":
        raise PantryError(f"{str(path)!r} is a pantry {manifest.stage} output, not a dataset")
    version = layout_version(where)
    if version is None:
        raise PantryError(f"{str(path)!r} is not a pantry dataset: it has no {keys.INFO_FILE}")
    if version != keys.SCHEMA_VERSION and not old_layout:
        raise _old_layout(path, version)
    if manifest is None and str(path) not in _WARNED_LEGACY:
        # Written before manifests existed: still read, since every file is checked against
        # the digests in info.json, but say so once.
        _WARNED_LEGACY.add(str(path))
        print(
            f"pantry: note: dataset {str(path)!r} has no {keys.MANIFEST_FILE} (written by an older "
            "pantry); reading it, checked against the digests in its info.json",
            file=sys.stderr,
        )
    return where


def info_file(folder: str | Path) -> Path:
    """The info.json of a dataset folder, in whichever layout it has."""
    folder = Path(folder)
    return folder / (keys.OLD_LAYOUTS[1][2] if layout_version(folder) == 1 else keys.INFO_FILE)


def table_files(folder: str | Path, table: str) -> list[str]:
    """The files of `table` (keys.NODES_DIR or keys.GRAPHS_DIR), relative to the folder, in order.

    Current layout: every `*.parquet` in the table's folder, by name (one written by
    `pantry generate`; a tool may shard it). Older layouts: their one file.
    """
    folder = Path(folder)
    version = layout_version(folder)
    if version in keys.OLD_LAYOUTS:
        return [keys.OLD_LAYOUTS[version][TABLES.index(table)]]
    return sorted(p.relative_to(folder).as_posix() for p in (folder / table).glob("*.parquet"))


def dataset_files(folder: str | Path) -> list[Path]:
    """info.json and every table file of a dataset folder (what its contents depend on)."""
    folder = Path(folder)
    return [info_file(folder), *(folder / name for table in TABLES for name in table_files(folder, table))]


def is_dataset(path: str | Path) -> bool:
    """True when `path` is a folder with a dataset's info.json (any layout); nothing is read."""
    return layout_version(path) is not None


def read_info(path: str | Path, old_layout: bool = False) -> dict:
    """The `info.json` of dataset folder `path`, after checking it is one pantry can read."""
    info_path = info_file(dataset_folder(path, old_layout))
    try:
        info = json.loads(info_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise PantryError(f"{str(info_path)!r} is not valid JSON: {err}") from None
    if not isinstance(info, dict) or "schema_version" not in info:
        raise PantryError(f"{str(info_path)!r} is not a pantry dataset info file: no schema_version")
    version = info["schema_version"]
    if old_layout and str(version) in {str(v) for v in keys.OLD_LAYOUTS}:
        return info
    if str(version) in {str(v) for v in keys.OLD_LAYOUTS}:
        raise _old_layout(path, int(version))
    _check_version(version, str(info_path))
    return info


def _check_version(version: object, where: str, old_layout: bool = False) -> None:
    readable = {str(v) for v in keys.READABLE_SCHEMA_VERSIONS}
    if old_layout:
        readable |= {str(v) for v in keys.OLD_LAYOUTS}
    if str(version) not in readable:
        shown = ", ".join(str(v) for v in keys.READABLE_SCHEMA_VERSIONS)
        raise PantryError(
            f"{where} has schema version {version!r}; this pantry reads schema versions {shown}"
        )


def _read_table(
    folder: Path, table: str, schema: pa.Schema, info: dict, old_layout: bool
) -> tuple[pa.Table, list[str]]:
    """All files of `table`, each checked against info.json's digest, as one table; their digests."""
    names = table_files(folder, table)
    digests = info.get("sha256") if isinstance(info.get("sha256"), dict) else {}
    recorded = sorted(n for n in digests if n.startswith(f"{table}/"))
    if not names and not recorded:
        raise PantryError(f"dataset file {str(folder / table)!r} is missing")
    missing = sorted(set(recorded) - set(names))
    if missing and layout_version(folder) == keys.SCHEMA_VERSION:
        raise PantryError(f"dataset file {str(folder / missing[0])!r} is missing")
    parts, shas = [], []
    for name in names:
        part, sha = _read_parquet(folder / name, schema, digests, name, old_layout)
        parts.append(part)
        shas.append(sha)
    return (parts[0] if len(parts) == 1 else pa.concat_tables(parts)), shas


def _read_parquet(
    path: Path, schema: pa.Schema, digests: dict, name: str, old_layout: bool = False
) -> tuple[pa.Table, str]:
    """The table at `path` and its sha256, checked against the digest `digests` holds for `name`."""
    if not path.is_file():
        raise PantryError(f"dataset file {str(path)!r} is missing")
    data = path.read_bytes()  # hashed as read: the bytes checked are the bytes parsed
    digest = hashlib.sha256(data).hexdigest()
    recorded = digests.get(name)
    if recorded is None:
        raise PantryError(
            f"{str(path)!r}: info.json records no sha256 for {name} (a file pantry did not write?); "
            "move it away or regenerate the dataset"
        )
    try:
        table = pq.read_table(pa.BufferReader(data))
    except (pa.ArrowException, OSError) as err:
        raise PantryError(f"{str(path)!r} is not a readable Parquet file: {_first(err)}") from None
    version = (table.schema.metadata or {}).get(keys.SCHEMA_VERSION_KEY)
    if version is None:
        raise PantryError(f"{str(path)!r} is not a pantry file: no schema version in its metadata")
    _check_version(version.decode(), str(path), old_layout)
    for column in schema.names:
        if column not in table.column_names:
            raise PantryError(f"{str(path)!r} lacks column {column!r}")
        if table.schema.field(column).type != schema.field(column).type:
            raise PantryError(
                f"{str(path)!r} column {column!r} is {table.schema.field(column).type}, "
                f"expected {schema.field(column).type}"
            )
    if digest != recorded:
        raise PantryError(
            f"{str(path)!r} does not match the sha256 recorded in info.json (changed or corrupted "
            "since it was written); regenerate the dataset"
        )
    return table.select(schema.names), digest


def _first(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _column(table: pa.Table | pa.RecordBatch, name: str) -> np.ndarray:
    return table.column(name).to_numpy()


def check_values(nodes: pa.Table, graphs: pa.Table, info: dict, where: str) -> None:
    """The ranges and cross-table consistency the schema implies (DESIGN.md section 4)."""
    layout = check_graphs(graphs, info, nodes.num_rows, where)
    check_nodes(nodes, 0, layout, where)


def _fail(where: str, problem: str) -> None:
    raise PantryError(f"dataset {where!r} is inconsistent: {problem}")


@dataclass(frozen=True)
class GraphLayout:
    """What the nodes table must follow, from a checked graphs table: where each graph's nodes
    end and the episode and step every node of it repeats. Lets the nodes table be checked a
    record batch at a time (pantry.dataset.stream) with the same rules as whole."""

    ends: np.ndarray  # (G,) one past each graph's last node row
    sizes: np.ndarray  # (G,) object counts
    episode: np.ndarray  # (G,)
    step: np.ndarray  # (G,)


def check_graphs(graphs: pa.Table, info: dict, n_nodes: int, where: str) -> GraphLayout:
    """The graphs table's own rules and its agreement with info.json and the node count."""
    n_graphs = graphs.num_rows
    if n_graphs == 0:
        _fail(where, "it holds no graphs")
    for name in keys.DEST:
        values = _column(graphs, name)
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            _fail(where, f"graphs column {name!r} holds {len(bad)} non-finite values (first in row {bad[0]})")
    kinds = _column(graphs, keys.ACTION_KIND)
    allowed = sorted(keys.ACTION_KIND_NAMES)
    if not np.isin(kinds, allowed).all():
        _fail(
            where,
            f"graphs column {keys.ACTION_KIND!r} holds codes outside {allowed}: "
            f"{sorted(set(kinds[~np.isin(kinds, allowed)].tolist()))[:5]}",
        )
    sizes = _column(graphs, keys.N_OBJECTS).astype(np.int64)
    if (sizes < 1).any():
        _fail(where, f"graphs column {keys.N_OBJECTS!r} holds counts < 1")
    if int(sizes.sum()) != n_nodes:
        _fail(where, f"the graphs table counts {int(sizes.sum())} nodes, the nodes table has {n_nodes}")
    if not np.array_equal(_column(graphs, keys.GRAPH_ID), np.arange(n_graphs)):
        _fail(where, f"graphs column {keys.GRAPH_ID!r} is not 0..{n_graphs - 1} in order")
    actor = _column(graphs, keys.ACTION_NODE).astype(np.int64)
    if ((actor < 0) | (actor >= sizes)).any():
        _fail(where, f"graphs column {keys.ACTION_NODE!r} names objects a graph does not have")
    counts = info.get("counts") if isinstance(info.get("counts"), dict) else {}
    for name, actual in (("graphs", n_graphs), ("nodes", n_nodes)):
        if name in counts and counts[name] != actual:
            _fail(where, f"info.json counts {counts[name]} {name}, the tables hold {actual}")
    episode, step = _column(graphs, keys.EPISODE_ID), _column(graphs, keys.STEP)
    return GraphLayout(np.cumsum(sizes), sizes, episode, step)


def check_nodes(nodes: pa.Table | pa.RecordBatch, first: int, layout: GraphLayout, where: str) -> None:
    """The rules of rows `first` .. `first + len(nodes)` of the nodes table, against `layout`."""
    rows = np.arange(first, first + nodes.num_rows)
    for name in (*keys.POS, *keys.GOAL, *keys.SIZE):
        values = _column(nodes, name)
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            _fail(
                where,
                f"nodes column {name!r} holds {len(bad)} non-finite values (first in row {first + bad[0]})",
            )
    for name in keys.SIZE:
        if (_column(nodes, name) <= 0).any():
            _fail(where, f"nodes column {name!r} holds sizes <= 0")
    labels = _column(nodes, keys.LABEL)
    if ((labels < 0) | (labels >= keys.N_CLASSES)).any():
        _fail(
            where,
            f"nodes column {keys.LABEL!r} holds codes outside 0..{keys.N_CLASSES - 1}: "
            f"{sorted(set(labels[(labels < 0) | (labels >= keys.N_CLASSES)].tolist()))[:5]}",
        )
    owner = np.searchsorted(layout.ends, rows, side="right")  # the graph each row belongs to
    if not np.array_equal(_column(nodes, keys.GRAPH_ID), owner):
        _fail(where, f"nodes column {keys.GRAPH_ID!r} does not follow the graphs table's object counts")
    starts = layout.ends[owner] - layout.sizes[owner]
    if not np.array_equal(_column(nodes, keys.NODE), rows - starts):
        _fail(where, f"nodes column {keys.NODE!r} is not 0..n-1 within each graph")
    for name, per_graph in ((keys.EPISODE_ID, layout.episode), (keys.STEP, layout.step)):
        if not np.array_equal(_column(nodes, name), per_graph[owner]):
            _fail(where, f"nodes and graphs disagree on {name!r}")


def read_tables(path: str | Path, old_layout: bool = False) -> tuple[pa.Table, pa.Table, dict]:
    """(nodes, graphs, info) of dataset folder `path`, verified; PantryError on anything foreign.

    Every file is hashed as it is read and compared with the sha256 in info.json,
    then the values are checked (check_values): a flipped byte, a hand edit or a
    file from another dataset is an error, never silently trained on. An older layout
    is refused with the command that converts it, unless `old_layout` (that command).
    """
    nodes, graphs, info, _ = read_verified(path, old_layout)
    return nodes, graphs, info


def read_verified(path: str | Path, old_layout: bool = False) -> tuple[pa.Table, pa.Table, dict, str]:
    """read_tables' tables and info, and the dataset's fingerprint."""
    info = read_info(path, old_layout)
    folder = dataset_folder(path, old_layout)
    nodes, nodes_sha = _read_table(folder, keys.NODES_DIR, NODES_SCHEMA, info, old_layout)
    graphs, graphs_sha = _read_table(folder, keys.GRAPHS_DIR, GRAPHS_SCHEMA, info, old_layout)
    check_values(nodes, graphs, info, str(path))
    return nodes, graphs, info, _fingerprint_of(nodes_sha, graphs_sha)


def _fingerprint_of(nodes_sha: list[str], graphs_sha: list[str]) -> str:
    # One file per table gives the same fingerprint as schema 2's two files did.
    return hashlib.sha256("".join(f"{sha}\n" for sha in nodes_sha + graphs_sha).encode()).hexdigest()


_FINGERPRINTS: dict[tuple, str] = {}  # (folder, stat of its files) -> fingerprint, this process


def fingerprint(path: str | Path) -> str:
    """Names the exact data a model saw: a hash of the tables' verified sha256 digests.

    Verified once per process per state of the files: the up-to-date checks of a
    protocol ask for the same datasets hundreds of times. The key holds each file's
    inode, size and modification and change times, so a file that is rewritten or
    touched in any way (the change time cannot be set back) is read and verified anew.
    """
    folder = dataset_folder(path)
    key = files_key(folder)
    if key is None:
        return read_verified(path)[3]  # the reader names what is missing
    if key not in _FINGERPRINTS:
        _FINGERPRINTS[key] = read_verified(path)[3]
    return _FINGERPRINTS[key]


def files_key(folder: Path) -> tuple | None:
    """(folder, inode, size, modification and change time of each of its files); None if one is gone."""
    try:
        stats = tuple(
            (p.name, s.st_ino, s.st_size, s.st_mtime_ns, s.st_ctime_ns)
            for p, s in ((p, p.stat()) for p in dataset_files(folder))
        )
    except OSError:
        return None
    return (str(folder.resolve()), stats)
