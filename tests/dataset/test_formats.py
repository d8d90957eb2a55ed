"""A dataset folder opens in the tools researchers use, and describes itself.

Each check goes through an outside library (pyarrow.dataset, duckdb, Hugging Face
`datasets`, pyarrow.compute) rather than pantry's own reader.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as pds
import pyarrow.parquet as pq
import pytest

from pantry import keys
from pantry.dataset import read_tables, write_dataset
from tests.conftest import generate_config


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmt") / "n4"
    write_dataset(out, generate_config("n_graphs=40", "seed=5", "n_objects=4"))
    return out


def test_layout_puts_tables_in_data_and_info_in_meta(folder) -> None:
    assert sorted(p.name for p in (folder / keys.DATA_DIR).iterdir()) == ["graphs.parquet", "nodes.parquet"]
    assert (folder / keys.INFO_FILE).is_file() and (folder / keys.CARD_FILE).is_file()
    nodes = pds.dataset(folder / keys.NODES_FILE, format="parquet").to_table()
    assert nodes.num_rows == 160 and nodes.column(keys.NODE).to_pylist()[:5] == [0, 1, 2, 3, 0]


def test_duckdb_joins_the_two_tables(folder) -> None:
    duckdb = pytest.importorskip("duckdb")
    sql = f"""
        SELECT g.action_kind, count(*) AS n
        FROM '{folder / keys.NODES_FILE}' AS n JOIN '{folder / keys.GRAPHS_FILE}' AS g USING (graph_id)
        WHERE n.node = g.action_node GROUP BY g.action_kind ORDER BY g.action_kind
    """
    rows = duckdb.sql(sql).fetchall()
    graphs = pq.read_table(folder / keys.GRAPHS_FILE)
    kinds = graphs.column(keys.ACTION_KIND).to_numpy()
    assert rows == [(int(k), int((kinds == k).sum())) for k in np.unique(kinds)]
    assert sum(n for _, n in rows) == 40


def test_hugging_face_datasets_loads_each_config(folder, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_DATASETS_CACHE", str(tmp_path / "hf"))
    datasets = pytest.importorskip("datasets")
    nodes = datasets.load_dataset(
        str(folder), keys.CONFIG_NODES, split="train", cache_dir=str(tmp_path / "hf")
    )
    graphs = datasets.load_dataset(
        str(folder), keys.CONFIG_GRAPHS, split="train", cache_dir=str(tmp_path / "hf")
    )
    assert nodes.num_rows == 160 and graphs.num_rows == 40
    assert set(nodes.column_names) == set(pq.read_schema(folder / keys.NODES_FILE).names)
    assert nodes[7][keys.NODE] == 3 and graphs[3][keys.GRAPH_ID] == 3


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
    assert f"config_name: {keys.CONFIG_NODES}\n  data_files: {keys.NODES_FILE}" in header
    assert f"config_name: {keys.CONFIG_GRAPHS}\n  data_files: {keys.GRAPHS_FILE}" in header
    assert "| `label` | int8 |" in card


def test_the_flat_schema_1_layout_still_reads(folder, tmp_path) -> None:
    old = tmp_path / "flat"
    old.mkdir()
    for name, legacy in keys.LEGACY_FILES.items():
        shutil.copy(folder / name, old / legacy)
    info = json.loads((old / "info.json").read_text())
    info["schema_version"] = 1
    (old / "info.json").write_text(json.dumps(info))
    nodes, graphs, read_info = read_tables(old)
    assert read_info["schema_version"] == 1 and nodes.num_rows == 160 and graphs.num_rows == 40


def test_docs_name_every_column_and_code() -> None:
    from pathlib import Path

    from pantry.dataset.features import GRAPH_FEATURES, NODE_FEATURES

    doc = (Path(__file__).parents[2] / "docs" / "data.md").read_text()
    for name, feature in {**NODE_FEATURES, **GRAPH_FEATURES}.items():
        assert f"| `{name}` | {feature.dtype} |" in doc
    for code, name in enumerate(keys.LABEL_NAMES):
        assert f"| {code} | `{name}` |" in doc
    assert f"| {keys.SCHEMA_VERSION} |" in doc  # the current version is in the version table
