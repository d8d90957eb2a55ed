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
from pantry.outputs import locate, read_manifest

_WARNED_LEGACY: set[str] = set()


def dataset_folder(path: str | Path) -> Path:
    """The folder holding the whole dataset `path` names (pantry.outputs.locate), checked."""
    path = Path(path)
    where = locate(path)
    if not where.exists():
        raise PantryError(f"dataset {str(path)!r} does not exist")
    if not where.is_dir():
        raise PantryError(f"dataset {str(path)!r} is not a folder")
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


def _read_parquet(path: Path, schema: pa.Schema) -> pa.Table:
    if not path.is_file():
        raise PantryError(f"dataset file {str(path)!r} is missing")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as err:
        raise PantryError(f"{str(path)!r} is not a readable Parquet file: {err}") from None
    version = (table.schema.metadata or {}).get(keys.SCHEMA_VERSION_KEY)
    if version is None:
        raise PantryError(f"{str(path)!r} is not a pantry file: no schema version in its metadata")
    _check_version(version.decode(), str(path))
    for name in schema.names:
        if name not in table.column_names:
            raise PantryError(f"{str(path)!r} lacks column {name!r}")
        if table.schema.field(name).type != schema.field(name).type:
            raise PantryError(
                f"{str(path)!r} column {name!r} is {table.schema.field(name).type}, "
                f"expected {schema.field(name).type}"
            )
    return table.select(schema.names)


def read_tables(path: str | Path) -> tuple[pa.Table, pa.Table, dict]:
    """(nodes, graphs, info) of dataset folder `path`; PantryError on anything foreign."""
    info = read_info(path)
    path = dataset_folder(path)
    nodes = _read_parquet(dataset_file(path, keys.NODES_FILE), NODES_SCHEMA)
    graphs = _read_parquet(dataset_file(path, keys.GRAPHS_FILE), GRAPHS_SCHEMA)
    n_nodes = int(np.sum(graphs.column(keys.N_OBJECTS).to_numpy()))
    if n_nodes != nodes.num_rows:
        raise PantryError(
            f"dataset {str(path)!r} is inconsistent: graphs.parquet counts {n_nodes} nodes, "
            f"nodes.parquet has {nodes.num_rows}"
        )
    return nodes, graphs, info


def fingerprint(path: str | Path) -> str:
    """sha256 over the dataset's two Parquet files: names the exact data a model saw."""
    digest = hashlib.sha256()
    folder = dataset_folder(path)
    for name in (keys.NODES_FILE, keys.GRAPHS_FILE):
        digest.update(dataset_file(folder, name).read_bytes())
    return digest.hexdigest()
