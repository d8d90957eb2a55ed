"""The Parquet contract: columns, determinism, atomic writes, and refusal of foreign files."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from pantry import keys
from pantry.dataset import read_tables, write_dataset
from pantry.dataset.schema import GRAPHS_SCHEMA, NODES_SCHEMA
from pantry.dataset.tensors import load_dataset, load_datasets
from pantry.errors import PantryError
from tests.conftest import generate_config


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "n5"
    info = write_dataset(out, generate_config("n_graphs=120", "seed=3"))
    return out, info


def test_columns_types_and_order(dataset) -> None:
    out, info = dataset
    nodes, graphs, _ = read_tables(out)
    assert nodes.schema.remove_metadata() == NODES_SCHEMA
    assert graphs.schema.remove_metadata() == GRAPHS_SCHEMA
    assert graphs.num_rows == 120 and nodes.num_rows == 600
    gid = nodes.column(keys.GRAPH_ID).to_numpy()
    node = nodes.column(keys.NODE).to_numpy()
    assert np.all(np.diff(gid * 1000 + node) > 0)  # sorted by graph_id, node
    meta = pq.read_schema(out / keys.NODES_FILE).metadata
    assert meta[keys.SCHEMA_VERSION_KEY] == str(keys.SCHEMA_VERSION).encode()
    kinds = set(graphs.column(keys.ACTION_KIND).to_pylist())
    assert kinds <= {keys.TARGET, keys.INTERMEDIATE}


def test_info_records_config_seed_counts_histogram(dataset) -> None:
    out, info = dataset
    on_disk = json.loads((out / keys.INFO_FILE).read_text())
    assert on_disk == info
    assert info["schema_version"] == keys.SCHEMA_VERSION and info["seed"] == 3
    assert info["config"]["n_objects"] == 5 and info["config"]["world"]["width"] == 0.8
    assert sum(info["label_histogram"].values()) == 600
    labels = read_tables(out)[0].column(keys.LABEL).to_numpy()
    assert info["label_histogram"]["leave"] == int((labels == keys.LEAVE).sum())


def test_episode_steps_follow_the_expert(dataset) -> None:
    """Consecutive states of an episode differ by exactly the logged move."""
    out, _ = dataset
    nodes, graphs, _ = read_tables(out)
    pos = np.stack([nodes.column(c).to_numpy() for c in keys.POS], 1).reshape(-1, 5, 3)
    ep = graphs.column(keys.EPISODE_ID).to_numpy()
    node = graphs.column(keys.ACTION_NODE).to_numpy()
    dest = np.stack([graphs.column(c).to_numpy() for c in keys.DEST], 1)
    for g in range(len(ep) - 1):
        if ep[g + 1] == ep[g]:
            expected = pos[g].copy()
            expected[node[g]] = dest[g]
            np.testing.assert_array_equal(pos[g + 1], expected)


def test_same_config_same_bytes(tmp_path) -> None:
    cfg = generate_config("n_graphs=60", "seed=11", "n_objects=7")
    write_dataset(tmp_path / "a", cfg)
    write_dataset(tmp_path / "b", cfg)
    for name in (keys.NODES_FILE, keys.GRAPHS_FILE, keys.INFO_FILE):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    other = write_dataset(tmp_path / "c", generate_config("n_graphs=60", "seed=12", "n_objects=7"))
    assert other["sha256"] != json.loads((tmp_path / "a" / keys.INFO_FILE).read_text())["sha256"]


def test_reader_tensors(dataset) -> None:
    out, _ = dataset
    data = load_dataset(out)
    assert data.features().shape == (600, 6) and data.features().dtype == torch.float32
    assert data.features(include_sizes=True).shape == (600, 9)
    assert data.n_graphs == 120 and data.batch.tolist()[:6] == [0, 0, 0, 0, 0, 1]
    sub = data.subset(torch.tensor([5, 2]))
    assert torch.equal(sub.pos[:5], data.pos[25:30]) and torch.equal(sub.y[5:], data.y[10:15])
    both = load_datasets([out, out])
    assert both.n_graphs == 240 and both.episode.max() > data.episode.max()
    assert both.batch[-1] == 239


def test_unknown_schema_version_is_refused(dataset, tmp_path) -> None:
    out, _ = dataset
    bad = tmp_path / "v99"
    shutil.copytree(out, bad)
    info = json.loads((out / keys.INFO_FILE).read_text())
    info["schema_version"] = 99
    (bad / keys.INFO_FILE).write_text(json.dumps(info))
    with pytest.raises(PantryError, match="schema version 99"):
        read_tables(bad)
    # the Parquet files carry the version too
    table = pq.read_table(out / keys.NODES_FILE)
    pq.write_table(table.replace_schema_metadata({keys.SCHEMA_VERSION_KEY: b"7"}), bad / keys.NODES_FILE)
    info["schema_version"] = keys.SCHEMA_VERSION
    (bad / keys.INFO_FILE).write_text(json.dumps(info))
    with pytest.raises(PantryError, match="schema version '7'"):
        read_tables(bad)


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (lambda p: None, "does not exist"),
        (lambda p: p.write_text("x"), "is not a folder"),
        (lambda p: p.mkdir(), "no meta/info.json"),
        (
            lambda p: ((p / keys.META_DIR).mkdir(parents=True), (p / keys.INFO_FILE).write_text("{nope")),
            "not valid JSON",
        ),
        (
            lambda p: (
                p.mkdir(),
                (p / "info.json").write_text('{"schema_version": 1}'),
                (p / "nodes.parquet").touch(),
            ),
            "schema-1 layout",
        ),
        (
            lambda p: (
                (p / keys.NODES_DIR).mkdir(parents=True),
                (p / keys.META_DIR).mkdir(),
                (p / keys.INFO_FILE).write_text(
                    json.dumps({"schema_version": keys.SCHEMA_VERSION, "sha256": {keys.NODES_FILE: "0" * 64}})
                ),
                (p / keys.NODES_FILE).write_text("junk"),
            ),
            "not a readable Parquet file",
        ),
    ],
)
def test_foreign_folders_are_refused_in_one_line(tmp_path, setup, message) -> None:
    path = tmp_path / "ds"
    setup(path)
    with pytest.raises(PantryError, match=message) as err:
        read_tables(path)
    assert "\n" not in str(err.value)
