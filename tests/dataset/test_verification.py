"""The reader verifies what it reads: recorded sha256 digests, value ranges, node/graph consistency."""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pantry import keys
from pantry.dataset import read_tables, write_dataset
from pantry.dataset.stream import stream_dataset
from pantry.errors import PantryError
from tests.conftest import generate_config


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("verify") / "ds"
    write_dataset(out, generate_config("n_graphs=30", "n_objects=4", "seed=7"))
    return out


def _edited(clean: Path, tmp_path: Path, name: str, edit: Callable[[pa.Table], pa.Table]) -> Path:
    """A copy of `clean` with table `name` edited and its digest in info.json brought up to date,
    so that only the value checks stand between the edit and the reader."""
    copy = tmp_path / "ds"
    shutil.copytree(clean, copy)
    table = pq.read_table(copy / name)
    pq.write_table(edit(table).replace_schema_metadata(table.schema.metadata), copy / name)
    info = json.loads((copy / keys.INFO_FILE).read_text())
    info["sha256"][name] = hashlib.sha256((copy / name).read_bytes()).hexdigest()
    (copy / keys.INFO_FILE).write_text(json.dumps(info))
    return copy


def _set(column: str, value_at: Callable[[np.ndarray], np.ndarray]) -> Callable[[pa.Table], pa.Table]:
    def edit(table: pa.Table) -> pa.Table:
        i = table.column_names.index(column)
        values = value_at(table.column(column).to_numpy().copy())
        return table.set_column(i, table.schema.field(i), pa.array(values, table.schema.field(i).type))

    return edit


def _at0(value):
    def put(values: np.ndarray) -> np.ndarray:
        values[0] = value
        return values

    return put


def test_a_flipped_byte_is_caught_by_the_digest(clean: Path, tmp_path) -> None:
    copy = tmp_path / "ds"
    shutil.copytree(clean, copy)
    data = bytearray((copy / keys.NODES_FILE).read_bytes())
    data[len(data) // 2] ^= 0x01
    (copy / keys.NODES_FILE).write_bytes(bytes(data))
    for reader in (read_tables, stream_dataset):
        with pytest.raises(PantryError, match=r"(does not match the sha256|not a readable Parquet)") as err:
            reader(copy)
        assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    "name, edit, message",
    [
        (keys.NODES_FILE, _set(keys.POS[0], _at0(np.nan)), "'pos_x' holds 1 non-finite values"),
        (keys.NODES_FILE, _set(keys.GOAL[2], _at0(np.inf)), "'goal_z' holds 1 non-finite values"),
        (keys.NODES_FILE, _set(keys.SIZE[1], _at0(0.0)), "sizes <= 0"),
        (keys.NODES_FILE, _set(keys.LABEL, _at0(5)), r"codes outside 0..2: \[5\]"),
        (keys.GRAPHS_FILE, _set(keys.ACTION_KIND, _at0(9)), r"codes outside \[0, 2\]: \[9\]"),
        (keys.GRAPHS_FILE, _set(keys.DEST[0], _at0(-np.inf)), "'dest_x' holds 1 non-finite"),
        (keys.NODES_FILE, _set(keys.GRAPH_ID, _at0(29)), "does not follow the graphs table"),
        (keys.NODES_FILE, _set(keys.NODE, _at0(3)), "not 0..n-1 within each graph"),
        (keys.GRAPHS_FILE, _set(keys.GRAPH_ID, _at0(99)), "is not 0..29 in order"),
        (keys.GRAPHS_FILE, _set(keys.ACTION_NODE, _at0(4)), "names objects a graph does not have"),
        (keys.GRAPHS_FILE, _set(keys.EPISODE_ID, _at0(77)), "disagree on 'episode_id'"),
        (keys.GRAPHS_FILE, lambda t: t.slice(0, 29), "counts 116 nodes, the nodes table has 120"),
        (keys.GRAPHS_FILE, lambda t: t.slice(0, 0), "holds no graphs"),
    ],
)
@pytest.mark.parametrize("read", ["whole", "streamed"])
def test_values_the_schema_rules_out_are_one_line_errors(clean, tmp_path, name, edit, message, read) -> None:
    # streamed: the nodes table in record batches of 7 rows, which cut graphs of 4 objects
    reader = read_tables if read == "whole" else lambda path: stream_dataset(path, batch_rows=7)
    with pytest.raises(PantryError, match=message) as err:
        reader(_edited(clean, tmp_path, name, edit))
    assert "\n" not in str(err.value)


def test_the_streamed_reader_names_the_row_of_a_bad_value_past_its_first_batch(clean, tmp_path) -> None:
    def at(row: int, value: float):
        def put(values: np.ndarray) -> np.ndarray:
            values[row] = value
            return values

        return put

    edited = _edited(clean, tmp_path, keys.NODES_FILE, _set(keys.POS[1], at(50, np.nan)))
    with pytest.raises(PantryError, match=r"'pos_y' holds 1 non-finite values \(first in row 50\)"):
        stream_dataset(edited, batch_rows=7)


def test_counts_in_info_must_match_the_tables(clean: Path, tmp_path) -> None:
    copy = tmp_path / "ds"
    shutil.copytree(clean, copy)
    info = json.loads((copy / keys.INFO_FILE).read_text())
    info["counts"]["graphs"] = 31
    (copy / keys.INFO_FILE).write_text(json.dumps(info))
    with pytest.raises(PantryError, match="info.json counts 31 graphs, the tables hold 30"):
        read_tables(copy)


def test_the_clean_dataset_reads(clean: Path) -> None:
    nodes, graphs, _ = read_tables(clean)
    assert graphs.num_rows == 30 and nodes.num_rows == 120
