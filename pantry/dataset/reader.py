"""Read pantry datasets back as validated Arrow tables (no torch: keeps `pantry generate` quick)."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pantry import keys
from pantry.dataset.schema import GRAPHS_SCHEMA, NODES_SCHEMA
from pantry.errors import PantryError
from pantry.outputs import existing_folder, read_manifest

_WARNED_LEGACY: set[str] = set()


def dataset_folder(path: str | Path) -> Path:
    """The folder holding the whole dataset `path` names (pantry.outputs.locate), checked."""
    path = Path(path)
    where = existing_folder(path, "dataset")
    manifest = read_manifest(where)
    if manifest is not None and manifest.stage != "generate":
        raise PantryError(f"{str(path)!r} is a pantry {manifest.stage} output, not a dataset")
    if not dataset_file(where, keys.INFO_FILE).is_file():
        raise PantryError(f"{str(path)!r} is not a pantry dataset: it has no {keys.INFO_FILE}")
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


def dataset_file(folder: str | Path, name: str) -> Path:
    """Where file `name` (keys.NODES_FILE, ...) of a dataset folder is, in either layout.

    Schema version 2 keeps the tables in data/ and info.json in meta/; version 1
    kept all three at the top. The layout is told by where info.json is.
    """
    folder = Path(folder)
    if not (folder / keys.INFO_FILE).is_file() and (folder / keys.LEGACY_FILES[keys.INFO_FILE]).is_file():
        return folder / keys.LEGACY_FILES[name]
    return folder / name


def is_dataset(path: str | Path) -> bool:
    """True when `path` is a folder with a dataset's info.json (either layout); nothing is read."""
    return dataset_file(path, keys.INFO_FILE).is_file()


def read_info(path: str | Path) -> dict:
    """The `info.json` of dataset folder `path`, after checking it is one pantry can read."""
    info_path = dataset_file(dataset_folder(path), keys.INFO_FILE)
    try:
        info = json.loads(info_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise PantryError(f"{str(info_path)!r} is not valid JSON: {err}") from None
    if not isinstance(info, dict) or "schema_version" not in info:
        raise PantryError(f"{str(info_path)!r} is not a pantry dataset info file: no schema_version")
    _check_version(info["schema_version"], str(info_path))
    return info


def _check_version(version: object, where: str) -> None:
    if str(version) not in {str(v) for v in keys.READABLE_SCHEMA_VERSIONS}:
        readable = ", ".join(str(v) for v in keys.READABLE_SCHEMA_VERSIONS)
        raise PantryError(
            f"{where} has schema version {version!r}; this pantry reads schema versions {readable}"
        )


def _read_parquet(path: Path, schema: pa.Schema, info: dict, name: str) -> tuple[pa.Table, str]:
    """The table at `path` and its sha256, checked against `info`'s digest for `name`."""
    if not path.is_file():
        raise PantryError(f"dataset file {str(path)!r} is missing")
    data = path.read_bytes()  # hashed as read: the bytes checked are the bytes parsed
    try:
        table = pq.read_table(pa.BufferReader(data))
    except (pa.ArrowException, OSError) as err:
        raise PantryError(f"{str(path)!r} is not a readable Parquet file: {_first(err)}") from None
    version = (table.schema.metadata or {}).get(keys.SCHEMA_VERSION_KEY)
    if version is None:
        raise PantryError(f"{str(path)!r} is not a pantry file: no schema version in its metadata")
    _check_version(version.decode(), str(path))
    for column in schema.names:
        if column not in table.column_names:
            raise PantryError(f"{str(path)!r} lacks column {column!r}")
        if table.schema.field(column).type != schema.field(column).type:
            raise PantryError(
                f"{str(path)!r} column {column!r} is {table.schema.field(column).type}, "
                f"expected {schema.field(column).type}"
            )
    digest = hashlib.sha256(data).hexdigest()
    digests = info.get("sha256") if isinstance(info.get("sha256"), dict) else {}
    recorded = digests.get(name, digests.get(keys.LEGACY_FILES[name]))
    if recorded is None:
        raise PantryError(f"{str(path)!r}: info.json records no sha256 for {name}; regenerate the dataset")
    if digest != recorded:
        raise PantryError(
            f"{str(path)!r} does not match the sha256 recorded in info.json (changed or corrupted "
            "since it was written); regenerate the dataset"
        )
    return table.select(schema.names), digest


def _first(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _column(table: pa.Table, name: str) -> np.ndarray:
    return table.column(name).to_numpy()


def check_values(nodes: pa.Table, graphs: pa.Table, info: dict, where: str) -> None:
    """The ranges and cross-table consistency the schema implies (DESIGN.md section 4)."""

    def fail(problem: str) -> None:
        raise PantryError(f"dataset {where!r} is inconsistent: {problem}")

    n_graphs, n_nodes = graphs.num_rows, nodes.num_rows
    if n_graphs == 0:
        fail("it holds no graphs")
    for table, file, names in (
        (nodes, "nodes", (*keys.POS, *keys.GOAL, *keys.SIZE)),
        (graphs, "graphs", keys.DEST),
    ):
        for name in names:
            values = _column(table, name)
            bad = np.flatnonzero(~np.isfinite(values))
            if len(bad):
                fail(f"{file} column {name!r} holds {len(bad)} non-finite values (first in row {bad[0]})")
    for name in keys.SIZE:
        if (_column(nodes, name) <= 0).any():
            fail(f"nodes column {name!r} holds sizes <= 0")
    labels = _column(nodes, keys.LABEL)
    if ((labels < 0) | (labels >= keys.N_CLASSES)).any():
        fail(
            f"nodes column {keys.LABEL!r} holds codes outside 0..{keys.N_CLASSES - 1}: "
            f"{sorted(set(labels[(labels < 0) | (labels >= keys.N_CLASSES)].tolist()))[:5]}"
        )
    kinds = _column(graphs, keys.ACTION_KIND)
    allowed = sorted(keys.ACTION_KIND_NAMES)
    if not np.isin(kinds, allowed).all():
        fail(
            f"graphs column {keys.ACTION_KIND!r} holds codes outside {allowed}: "
            f"{sorted(set(kinds[~np.isin(kinds, allowed)].tolist()))[:5]}"
        )
    sizes = _column(graphs, keys.N_OBJECTS).astype(np.int64)
    if (sizes < 1).any():
        fail(f"graphs column {keys.N_OBJECTS!r} holds counts < 1")
    if int(sizes.sum()) != n_nodes:
        fail(f"graphs.parquet counts {int(sizes.sum())} nodes, nodes.parquet has {n_nodes}")
    if not np.array_equal(_column(graphs, keys.GRAPH_ID), np.arange(n_graphs)):
        fail(f"graphs column {keys.GRAPH_ID!r} is not 0..{n_graphs - 1} in order")
    owner = np.repeat(np.arange(n_graphs), sizes)
    if not np.array_equal(_column(nodes, keys.GRAPH_ID), owner):
        fail(f"nodes column {keys.GRAPH_ID!r} does not follow graphs.parquet's object counts")
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    if not np.array_equal(_column(nodes, keys.NODE), np.arange(n_nodes) - np.repeat(starts, sizes)):
        fail(f"nodes column {keys.NODE!r} is not 0..n-1 within each graph")
    for name in (keys.EPISODE_ID, keys.STEP):
        if not np.array_equal(_column(nodes, name), np.repeat(_column(graphs, name), sizes)):
            fail(f"nodes and graphs disagree on {name!r}")
    actor = _column(graphs, keys.ACTION_NODE).astype(np.int64)
    if ((actor < 0) | (actor >= sizes)).any():
        fail(f"graphs column {keys.ACTION_NODE!r} names objects a graph does not have")
    counts = info.get("counts") if isinstance(info.get("counts"), dict) else {}
    for name, actual in (("graphs", n_graphs), ("nodes", n_nodes)):
        if name in counts and counts[name] != actual:
            fail(f"info.json counts {counts[name]} {name}, the tables hold {actual}")


def read_tables(path: str | Path) -> tuple[pa.Table, pa.Table, dict]:
    """(nodes, graphs, info) of dataset folder `path`, verified; PantryError on anything foreign.

    Every file is hashed as it is read and compared with the sha256 in info.json,
    then the values are checked (check_values): a flipped byte, a hand edit or a
    file from another dataset is an error, never silently trained on.
    """
    nodes, graphs, info, _ = read_verified(path)
    return nodes, graphs, info


def read_verified(path: str | Path) -> tuple[pa.Table, pa.Table, dict, str]:
    """read_tables' tables and info, and the dataset's fingerprint."""
    info = read_info(path)
    folder = dataset_folder(path)
    nodes, nodes_sha = _read_parquet(
        dataset_file(folder, keys.NODES_FILE), NODES_SCHEMA, info, keys.NODES_FILE
    )
    graphs, graphs_sha = _read_parquet(
        dataset_file(folder, keys.GRAPHS_FILE), GRAPHS_SCHEMA, info, keys.GRAPHS_FILE
    )
    check_values(nodes, graphs, info, str(path))
    return nodes, graphs, info, _fingerprint_of(nodes_sha, graphs_sha)


def _fingerprint_of(nodes_sha: str, graphs_sha: str) -> str:
    return hashlib.sha256(f"{nodes_sha}\n{graphs_sha}\n".encode()).hexdigest()


_FINGERPRINTS: dict[tuple, str] = {}  # (folder, stat of its files) -> fingerprint, this process


def fingerprint(path: str | Path) -> str:
    """Names the exact data a model saw: a hash of the two tables' verified sha256 digests.

    Verified once per process per state of the files: the up-to-date checks of a
    protocol ask for the same datasets hundreds of times. The key holds each file's
    inode, size and modification and change times, so a file that is rewritten or
    touched in any way (the change time cannot be set back) is read and verified anew.
    """
    folder = dataset_folder(path)
    files = [dataset_file(folder, name) for name in (keys.INFO_FILE, keys.NODES_FILE, keys.GRAPHS_FILE)]
    try:
        stats = tuple((s.st_ino, s.st_size, s.st_mtime_ns, s.st_ctime_ns) for s in map(Path.stat, files))
    except OSError:
        return read_verified(path)[3]  # the reader names what is missing
    key = (str(folder.resolve()), stats)
    if key not in _FINGERPRINTS:
        _FINGERPRINTS[key] = read_verified(path)[3]
    return _FINGERPRINTS[key]
