"""A dataset folder opens in the tools researchers use, and describes itself.

Each check goes through an outside library (pyarrow.dataset, duckdb, Hugging Face
`datasets`, pyarrow.compute) rather than pantry's own reader.
"""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as pds
import pyarrow.parquet as pq
import pytest

from pantry import keys
from pantry.dataset import fingerprint, read_info, read_tables, write_dataset
from pantry.dataset.features import GRAPH_FEATURES, NODE_FEATURES
from pantry.dataset.reader import layout_version
from pantry.dataset.shards import merge_shards
from pantry.errors import PantryError
from tests.conftest import generate_config


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmt") / "n4"
    write_dataset(out, generate_config("n_graphs=40", "seed=5", "n_objects=4"))
    return out


N_GRAPHS, N_OBJECTS = 40, 4  # the fixture's config: 40 states of 4 objects, 160 node rows
ROWS = {keys.NODES_DIR: N_GRAPHS * N_OBJECTS, keys.GRAPHS_DIR: N_GRAPHS}
COLUMNS = {keys.NODES_DIR: list(NODE_FEATURES), keys.GRAPHS_DIR: list(GRAPH_FEATURES)}


def test_layout_is_one_folder_per_table_and_info_in_meta(folder) -> None:
    assert sorted(p.name for p in (folder / keys.DATA_DIR).iterdir()) == ["graphs", "nodes"]
    assert [p.name for p in (folder / keys.NODES_DIR).iterdir()] == [keys.NODES_FILE.split("/")[-1]]
    assert [p.name for p in (folder / keys.GRAPHS_DIR).iterdir()] == [keys.GRAPHS_FILE.split("/")[-1]]
    assert (folder / keys.INFO_FILE).is_file() and (folder / keys.CARD_FILE).is_file()


# Each tool opens a table's folder as a user would, knowing nothing of pantry: one table,
# its own columns, every row (the row counts follow from the config alone).
@pytest.mark.parametrize("table", [keys.NODES_DIR, keys.GRAPHS_DIR])
def test_pyarrow_dataset_opens_one_table_per_folder(folder, table) -> None:
    opened = pds.dataset(folder / table, format="parquet").to_table()
    assert opened.num_rows == ROWS[table] and opened.column_names == COLUMNS[table]


@pytest.mark.parametrize("table", [keys.NODES_DIR, keys.GRAPHS_DIR])
def test_pandas_opens_one_table_per_folder(folder, table) -> None:
    pandas = pytest.importorskip("pandas")
    frame = pandas.read_parquet(folder / table)
    assert len(frame) == ROWS[table] and list(frame.columns) == COLUMNS[table]
    assert frame[keys.GRAPH_ID].is_monotonic_increasing and frame[keys.GRAPH_ID].iloc[-1] == N_GRAPHS - 1


@pytest.mark.parametrize("table", [keys.NODES_DIR, keys.GRAPHS_DIR])
def test_duckdb_opens_one_table_per_folder(folder, table) -> None:
    duckdb = pytest.importorskip("duckdb")
    relation = duckdb.sql(f"FROM '{folder / table}/*.parquet'")
    assert relation.columns == COLUMNS[table]
    assert duckdb.sql(
        f"SELECT count(*), count(DISTINCT graph_id) FROM '{folder / table}/*.parquet'"
    ).fetchall() == [(ROWS[table], N_GRAPHS)]


@pytest.mark.parametrize("table", [keys.NODES_DIR, keys.GRAPHS_DIR])
def test_polars_opens_one_table_per_folder(folder, table) -> None:
    polars = pytest.importorskip("polars")
    frame = polars.read_parquet(folder / table)
    assert frame.height == ROWS[table] and frame.columns == COLUMNS[table]
    assert frame[keys.GRAPH_ID].n_unique() == N_GRAPHS


def test_duckdb_joins_the_two_tables(folder) -> None:
    duckdb = pytest.importorskip("duckdb")
    sql = f"""
        SELECT g.action_kind, count(*) AS n
        FROM '{folder / keys.NODES_DIR}/*.parquet' AS n
        JOIN '{folder / keys.GRAPHS_DIR}/*.parquet' AS g USING (graph_id)
        WHERE n.node = g.action_node GROUP BY g.action_kind ORDER BY g.action_kind
    """
    rows = duckdb.sql(sql).fetchall()
    graphs = pq.read_table(folder / keys.GRAPHS_FILE)
    kinds = graphs.column(keys.ACTION_KIND).to_numpy()
    assert rows == [(int(k), int((kinds == k).sum())) for k in np.unique(kinds)]
    assert sum(n for _, n in rows) == N_GRAPHS


@pytest.fixture
def hf(tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_DATASETS_CACHE", str(tmp_path / "hf"))
    return pytest.importorskip("datasets")


def test_hugging_face_datasets_loads_each_config_with_class_labels(folder, tmp_path, hf) -> None:
    cache = str(tmp_path / "hf")
    nodes = hf.load_dataset(str(folder), keys.CONFIG_NODES, split="train", cache_dir=cache)
    graphs = hf.load_dataset(str(folder), keys.CONFIG_GRAPHS, split="train", cache_dir=cache)
    assert nodes.num_rows == ROWS[keys.NODES_DIR] and graphs.num_rows == ROWS[keys.GRAPHS_DIR]
    assert nodes.column_names == COLUMNS[keys.NODES_DIR] and graphs.column_names == COLUMNS[keys.GRAPHS_DIR]
    assert nodes[7][keys.NODE] == 3 and graphs[3][keys.GRAPH_ID] == 3
    label, kind = nodes.features[keys.LABEL], graphs.features[keys.ACTION_KIND]
    assert isinstance(label, hf.ClassLabel) and label.names == ["target", "leave", "intermediate"]
    assert (
        isinstance(kind, hf.ClassLabel) and kind.int2str(2) == "intermediate" and kind.int2str(0) == "target"
    )
    labels = pq.read_table(folder / keys.NODES_FILE).column(keys.LABEL).to_pylist()
    assert nodes[keys.LABEL] == labels  # the codes unchanged by the cast


@pytest.mark.parametrize("table", [keys.NODES_DIR, keys.GRAPHS_DIR])
def test_hugging_face_datasets_opens_one_table_per_folder(folder, tmp_path, hf, table) -> None:
    opened = hf.load_dataset(str(folder / table), split="train", cache_dir=str(tmp_path / "hf"))
    assert opened.num_rows == ROWS[table] and opened.column_names == COLUMNS[table]


def test_info_names_the_one_train_split(folder) -> None:
    info = json.loads((folder / keys.INFO_FILE).read_text())
    episodes = len(set(pq.read_table(folder / keys.GRAPHS_FILE).column(keys.EPISODE_ID).to_pylist()))
    assert info["splits"] == {
        "train": {
            "graph_id": [0, N_GRAPHS],
            "episode_id": [0, episodes],
            "num_graphs": N_GRAPHS,
            "num_nodes": N_GRAPHS * N_OBJECTS,
        }
    }


def test_schema_is_non_null_sorted_and_carries_units_and_classes(folder) -> None:
    schema = pq.read_schema(folder / keys.NODES_FILE)
    assert not any(field.nullable for field in schema)
    assert schema.field(keys.POS[2]).metadata[keys.FIELD_UNIT] == b"m"
    classes = json.loads(schema.field(keys.LABEL).metadata[keys.FIELD_CLASSES])
    assert classes == {"0": "target", "1": "leave", "2": "intermediate"}
    kinds = json.loads(
        pq.read_schema(folder / keys.GRAPHS_FILE).field(keys.ACTION_KIND).metadata[keys.FIELD_CLASSES]
    )
    assert kinds == {"0": "target", "2": "intermediate"}
    sorting = pq.ParquetFile(folder / keys.NODES_FILE).metadata.row_group(0).sorting_columns
    assert [schema.names[c.column_index] for c in sorting] == [keys.GRAPH_ID, keys.NODE]
    assert not any(c.descending for c in sorting)


def test_info_features_and_stats_match_the_data(folder) -> None:
    info = json.loads((folder / keys.INFO_FILE).read_text())
    nodes = pq.read_table(folder / keys.NODES_FILE)
    features = info["features"][keys.CONFIG_NODES]
    assert set(features) == set(nodes.column_names)  # every column described
    for name, feature in features.items():
        assert pa.type_for_alias(feature["dtype"]) == nodes.schema.field(name).type
        assert feature["shape"] == [1] and feature["meaning"]
    assert features[keys.GOAL[0]]["unit"] == "m" and features[keys.LABEL]["unit"] is None
    assert features[keys.LABEL]["classes"] == {"0": "target", "1": "leave", "2": "intermediate"}
    for name in (keys.POS[0], keys.SIZE[2], keys.STEP):
        stats = info["stats"][keys.CONFIG_NODES][name]
        column = nodes.column(name)
        assert stats["min"] == pc.min(column).as_py() and stats["max"] == pc.max(column).as_py()
        assert stats["mean"] == pytest.approx(pc.mean(column).as_py(), rel=1e-12)
        assert stats["std"] == pytest.approx(pc.stddev(column, ddof=0).as_py(), rel=1e-12)
    labels = nodes.column(keys.LABEL).to_pylist()
    assert info["stats"][keys.CONFIG_NODES][keys.LABEL]["counts"] == [labels.count(c) for c in range(3)]
    types = info["stats"][keys.CONFIG_NODES][keys.OBJECT_TYPE]["counts"]
    assert sum(types.values()) == 160 and set(types) == set(nodes.column(keys.OBJECT_TYPE).to_pylist())


def test_card_names_both_configs(folder) -> None:
    card = (folder / keys.CARD_FILE).read_text()
    header = card.split("---")[1]
    assert f"config_name: {keys.CONFIG_NODES}\n  data_files: {keys.NODES_DIR}/*.parquet" in header
    assert f"config_name: {keys.CONFIG_GRAPHS}\n  data_files: {keys.GRAPHS_DIR}/*.parquet" in header
    assert "| `label` | int8 |" in card


def _old_layout(folder, tmp_path, version: int):
    """`folder` rewritten as schema `version` wrote it: its files where that layout kept them,
    the version in info.json and in the Parquet metadata, the digests renamed."""
    old = tmp_path / f"v{version}"
    info = json.loads((folder / keys.INFO_FILE).read_text())
    info["schema_version"], info["sha256"] = version, {}
    for current, legacy in zip((keys.NODES_FILE, keys.GRAPHS_FILE), keys.OLD_LAYOUTS[version][:2]):
        (old / legacy).parent.mkdir(parents=True, exist_ok=True)
        table = pq.read_table(folder / current)
        table = table.replace_schema_metadata({keys.SCHEMA_VERSION_KEY: str(version).encode()})
        pq.write_table(table, old / legacy, compression="zstd")
        info["sha256"][legacy] = hashlib.sha256((old / legacy).read_bytes()).hexdigest()
    (old / keys.OLD_LAYOUTS[version][2]).parent.mkdir(parents=True, exist_ok=True)
    (old / keys.OLD_LAYOUTS[version][2]).write_text(json.dumps(info))
    return old


@pytest.mark.parametrize("version", [1, 2])
def test_an_old_layout_is_refused_in_one_line_that_says_how_to_convert(folder, tmp_path, version) -> None:
    old = _old_layout(folder, tmp_path, version)
    for read in (read_tables, read_info, fingerprint):
        with pytest.raises(PantryError) as err:
            read(old)
        line = str(err.value)
        assert "\n" not in line and f"schema-{version} layout" in line
        assert f"pantry merge shards=[{old}] out={old} overwrite=true" in line


@pytest.mark.parametrize("version", [1, 2])
def test_the_conversion_the_error_names_gives_the_dataset_generate_writes(folder, tmp_path, version) -> None:
    old = _old_layout(folder, tmp_path, version)
    merge_shards([old], old, overwrite=True)  # what `pantry merge shards=[old] out=old overwrite=true` runs
    assert layout_version(old) == keys.SCHEMA_VERSION
    for name in (keys.NODES_FILE, keys.GRAPHS_FILE):  # byte for byte what generate wrote
        assert (old / name).read_bytes() == (folder / name).read_bytes()
    assert sorted(p.name for p in old.iterdir() if not p.name.startswith(".")) == [
        "README.md",
        "data",
        "meta",
    ]
    nodes, graphs, _ = read_tables(old)
    assert nodes.num_rows == ROWS[keys.NODES_DIR] and graphs.num_rows == ROWS[keys.GRAPHS_DIR]


def test_a_table_split_over_files_reads_whole_and_a_file_info_does_not_name_is_refused(
    folder, tmp_path
) -> None:
    sharded = tmp_path / "sharded"
    shutil.copytree(folder, sharded)
    info = json.loads((sharded / keys.INFO_FILE).read_text())
    whole = pq.read_table(folder / keys.NODES_FILE)
    (sharded / keys.NODES_FILE).unlink()
    del info["sha256"][keys.NODES_FILE]
    for k, (start, stop) in enumerate([(0, 100), (100, 160)]):
        name = f"{keys.NODES_DIR}/part-{k}.parquet"
        pq.write_table(whole.slice(start, stop - start), sharded / name)
        info["sha256"][name] = hashlib.sha256((sharded / name).read_bytes()).hexdigest()
    (sharded / keys.INFO_FILE).write_text(json.dumps(info))
    (sharded / keys.MANIFEST_FILE).unlink()  # hand-made: no manifest (read with a note)
    nodes, _, _ = read_tables(sharded)
    assert nodes.equals(whole.select(nodes.column_names))
    pq.write_table(whole.slice(0, 4), sharded / keys.NODES_DIR / "stray.parquet")
    with pytest.raises(PantryError, match="records no sha256"):
        read_tables(sharded)
    (sharded / keys.NODES_DIR / "stray.parquet").unlink()
    (sharded / keys.NODES_DIR / "part-1.parquet").unlink()
    with pytest.raises(PantryError, match="part-1.parquet' is missing"):
        read_tables(sharded)


def test_docs_name_every_column_and_code() -> None:
    from pathlib import Path

    from pantry.dataset.features import GRAPH_FEATURES, NODE_FEATURES

    doc = (Path(__file__).parents[2] / "docs" / "data.md").read_text()
    for name, feature in {**NODE_FEATURES, **GRAPH_FEATURES}.items():
        assert f"| `{name}` | {feature.dtype} |" in doc
    for code, name in enumerate(keys.LABEL_NAMES):
        assert f"| {code} | `{name}` |" in doc
    assert f"| {keys.SCHEMA_VERSION} |" in doc  # the current version is in the version table
