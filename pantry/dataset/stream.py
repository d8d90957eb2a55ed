"""A dataset read into training tensors a record batch at a time (`pantry train stream=true`).

`pantry.dataset.tensors.load_dataset` reads each file's bytes whole, parses the whole
table and then converts it: at its peak a dataset is held three times over (file bytes,
an Arrow table of ~100 bytes per object, the tensors). Here each file is hashed in
chunks, the graphs table (a row per state) is read whole, and the nodes table is read
in record batches of the columns training uses, each checked by the reader's rules
(`check_nodes`) and copied into tensors allocated once: what stays is the tensors
alone (52 bytes per object, 36 per state), and what passes through is one batch.

The result is the GraphDataset `load_dataset` gives, value for value and with the
same fingerprint, so a run trains to the same bytes whichever reader it used.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from pantry import keys
from pantry.dataset import reader
from pantry.dataset.schema import GRAPHS_SCHEMA, NODES_SCHEMA
from pantry.dataset.tensors import GraphDataset, concat_datasets, world_constants
from pantry.errors import PantryError

BATCH_ROWS = 1 << 16  # nodes rows per record batch: ~6 MB of Arrow in flight
HASH_CHUNK = 1 << 22
# The nodes columns training needs (object_type, the widest, is never read) and their checks.
NODE_COLUMNS = (
    keys.GRAPH_ID,
    keys.NODE,
    keys.EPISODE_ID,
    keys.STEP,
    *keys.POS,
    *keys.GOAL,
    *keys.SIZE,
    keys.LABEL,
)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(HASH_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _open(folder: Path, name: str, schema: pa.Schema, digests: dict) -> tuple[pq.ParquetFile, str]:
    """The Parquet file `name` of the dataset, its sha256 checked against info.json and its
    schema against the contract, with the reader's messages; nothing but its footer parsed."""
    path = folder / name
    if not path.is_file():
        raise PantryError(f"dataset file {str(path)!r} is missing")
    recorded = digests.get(name)
    if recorded is None:
        raise PantryError(
            f"{str(path)!r}: info.json records no sha256 for {name} (a file pantry did not write?); "
            "move it away or regenerate the dataset"
        )
    # Hashed before it is parsed, not as it is parsed (the whole-file reader hashes the bytes
    # it parses): a file rewritten in between is read unchecked; a run's fingerprint is the
    # digests, so a dataset rewritten during training is still told by its next run.
    digest = _sha256(path)
    try:
        parquet = pq.ParquetFile(path)
    except (pa.ArrowException, OSError) as err:
        raise PantryError(f"{str(path)!r} is not a readable Parquet file: {reader._first(err)}") from None
    found = parquet.schema_arrow
    version = (found.metadata or {}).get(keys.SCHEMA_VERSION_KEY)
    if version is None:
        raise PantryError(f"{str(path)!r} is not a pantry file: no schema version in its metadata")
    reader._check_version(version.decode(), str(path))
    for column in schema.names:
        if column not in found.names:
            raise PantryError(f"{str(path)!r} lacks column {column!r}")
        if found.field(column).type != schema.field(column).type:
            raise PantryError(
                f"{str(path)!r} column {column!r} is {found.field(column).type}, expected {schema.field(column).type}"
            )
    if digest != recorded:
        raise PantryError(
            f"{str(path)!r} does not match the sha256 recorded in info.json (changed or corrupted "
            "since it was written); regenerate the dataset"
        )
    return parquet, digest


def _files(folder: Path, table: str, digests: dict) -> list[str]:
    names = reader.table_files(folder, table)
    recorded = sorted(n for n in digests if n.startswith(f"{table}/"))
    if not names and not recorded:
        raise PantryError(f"dataset file {str(folder / table)!r} is missing")
    missing = sorted(set(recorded) - set(names))
    if missing:
        raise PantryError(f"dataset file {str(folder / missing[0])!r} is missing")
    return names


def stream_dataset(path: str | Path, batch_rows: int | None = None) -> GraphDataset:
    """Dataset folder `path` as the GraphDataset `load_dataset` gives, read in record batches
    of `batch_rows` nodes rows (BATCH_ROWS)."""
    batch_rows = batch_rows or BATCH_ROWS
    info = reader.read_info(path)
    folder = reader.dataset_folder(path)
    digests = info.get("sha256") if isinstance(info.get("sha256"), dict) else {}
    opened = {t: [_open(folder, n, s, digests) for n in _files(folder, t, digests)]
              for t, s in ((keys.NODES_DIR, NODES_SCHEMA), (keys.GRAPHS_DIR, GRAPHS_SCHEMA))}  # fmt: skip
    graph_parts = [p.read(columns=GRAPHS_SCHEMA.names) for p, _ in opened[keys.GRAPHS_DIR]]
    graphs = graph_parts[0] if len(graph_parts) == 1 else pa.concat_tables(graph_parts)
    n_nodes = sum(p.metadata.num_rows for p, _ in opened[keys.NODES_DIR])
    layout = reader.check_graphs(graphs, info, n_nodes, str(path))
    pos, goal, sizes = (np.empty((n_nodes, 3), np.float32) for _ in range(3))
    y = np.empty(n_nodes, np.int64)
    row = 0
    for parquet, _ in opened[keys.NODES_DIR]:
        for chunk in parquet.iter_batches(batch_size=batch_rows, columns=list(NODE_COLUMNS)):
            reader.check_nodes(chunk, row, layout, str(path))
            end = row + chunk.num_rows
            for target, names in ((pos, keys.POS), (goal, keys.GOAL), (sizes, keys.SIZE)):
                for axis, name in enumerate(names):  # float64 -> float32, as load_dataset casts
                    target[row:end, axis] = chunk.column(name).to_numpy()
            y[row:end] = chunk.column(keys.LABEL).to_numpy()
            row = end
    shas = [sha for t in (keys.NODES_DIR, keys.GRAPHS_DIR) for _, sha in opened[t]]
    digest = reader._fingerprint_of(shas[: len(opened[keys.NODES_DIR])], shas[len(opened[keys.NODES_DIR]) :])
    key = reader.files_key(folder)
    if key is not None:  # later fingerprint() calls need not read it whole again
        reader._FINGERPRINTS[key] = digest
    n_objects = torch.from_numpy(layout.sizes.astype(np.int64))
    constants = world_constants(info)
    world = None
    if constants is not None:
        world = torch.tensor(constants, dtype=torch.float32).expand(len(n_objects), -1).contiguous()
    return GraphDataset(
        pos=torch.from_numpy(pos),
        goal=torch.from_numpy(goal),
        sizes=torch.from_numpy(sizes),
        y=torch.from_numpy(y),
        batch=torch.repeat_interleave(torch.arange(len(n_objects)), n_objects),
        n_objects=n_objects,
        episode=torch.from_numpy(layout.episode.astype(np.int64)),
        fingerprints=(digest,),
        world=world,
    )


def stream_datasets(paths: list[str] | tuple[str, ...], batch_rows: int | None = None) -> GraphDataset:
    """`load_datasets` through `stream_dataset`: the folders read in batches and concatenated."""
    return concat_datasets([stream_dataset(p, batch_rows) for p in paths])
