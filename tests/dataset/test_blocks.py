"""Generation in blocks: any worker count and any shard split merged give the same bytes.

The dataset is a sequence of blocks, each from its own random stream; these tests
hold the generator to what that promises (docs/generation.md), and hold the
states it writes to the independent reference labeller of tests/reference.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pantry import keys
from pantry.dataset import read_tables, write_dataset
from pantry.dataset.generate import NOT_CONTENT, block_states, generate_block
from pantry.dataset.shards import merge_shards
from pantry.errors import PantryError
from pantry.world import Scene, Table
from tests import reference as ref
from tests.conftest import generate_config

BASE = ("n_graphs=130", "block_size=30", "seed=4", "progress=false")  # 5 blocks, the last one 10 states
FILES = (keys.NODES_FILE, keys.GRAPHS_FILE)


@pytest.fixture(scope="module")
def whole(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("whole") / "data"
    write_dataset(out, generate_config(*BASE))
    return out


def same_dataset(a: Path, b: Path) -> None:
    """Byte-identical Parquet; info.json equal but for the keys that say where and how it was written."""
    for name in FILES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    info_a, info_b = (json.loads((p / keys.INFO_FILE).read_text()) for p in (a, b))
    for info in (info_a, info_b):
        for key in NOT_CONTENT:
            info["config"].pop(key)
    assert info_a == info_b


def test_worker_processes_write_the_same_bytes(whole: Path, tmp_path: Path) -> None:
    write_dataset(tmp_path / "w2", generate_config(*BASE, "workers=2"))
    same_dataset(whole, tmp_path / "w2")


@pytest.mark.parametrize("count", [2, 3, 5])
def test_merged_shards_are_the_unsharded_dataset(whole: Path, tmp_path: Path, count: int) -> None:
    shards = []
    for k in reversed(range(count)):  # merge takes them in any order
        shards.append(tmp_path / f"s{k}")
        write_dataset(shards[-1], generate_config(*BASE, f"shard={k}", f"num_shards={count}"))
    merge_shards(shards, tmp_path / "merged")
    same_dataset(whole, tmp_path / "merged")


def test_blocks_fill_exactly_and_episodes_are_renumbered(whole: Path) -> None:
    nodes, graphs, info = read_tables(whole)
    assert graphs.num_rows == 130 and nodes.num_rows == 130 * 5
    assert [row[0] for row in info["blocks"]] == [30, 30, 30, 30, 10]
    assert info["generator_version"] == 2
    episode = graphs.column(keys.EPISODE_ID).to_numpy()
    step = graphs.column(keys.STEP).to_numpy()
    assert np.array_equal(graphs.column(keys.GRAPH_ID).to_numpy(), np.arange(130))
    # episodes count up by one, and each starts at step 0 and counts on
    new = np.r_[True, np.diff(episode) != 0]
    assert np.all(np.diff(episode) >= 0) and np.all(np.diff(episode) <= 1)
    assert np.all(step[new] == 0) and np.all(step[~new] == step[np.flatnonzero(~new) - 1] + 1)
    assert episode[-1] + 1 == info["counts"]["episodes"] == sum(row[1] for row in info["blocks"])
    # a block is its own stream: block 2 alone is rows 60..89 of the whole
    cfg = generate_config(*BASE)
    block = generate_block(cfg, 2)
    assert len(block.step) == block_states(cfg, 2) == 30
    pos = np.stack([nodes.column(c).to_numpy() for c in keys.POS], axis=-1).reshape(130, 5, 3)
    np.testing.assert_array_equal(block.pos, pos[60:90])


def test_generated_states_agree_with_the_reference_expert(whole: Path) -> None:
    """Labels, move choice and parking poses of written states, recomputed by the loop-per-object reference."""
    nodes, graphs, _ = read_tables(whole)

    def per_node(columns: tuple[str, ...]) -> np.ndarray:
        return np.stack([nodes.column(c).to_numpy() for c in columns], axis=-1).reshape(-1, 5, 3)

    sizes, pos, goal = per_node(keys.SIZE), per_node(keys.POS), per_node(keys.GOAL)
    labels = nodes.column(keys.LABEL).to_numpy().reshape(-1, 5)
    node = graphs.column(keys.ACTION_NODE).to_numpy()
    kind = graphs.column(keys.ACTION_KIND).to_numpy()
    dest = np.stack([graphs.column(c).to_numpy() for c in keys.DEST], axis=-1)
    for g in range(len(node)):
        state = ref.RefState.of(sizes[g], pos[g], goal[g])
        want = ref.analyse(state).labels
        assert labels[g].tolist() == want, g
        assert (int(node[g]), int(kind[g])) == ref.choose(state, want), g
        expected = goal[g, node[g]] if kind[g] == ref.TARGET else ref.intermediate_pose(state, int(node[g]))
        np.testing.assert_array_equal(dest[g], np.asarray(expected, dtype=float))
        assert ref.move_problem(state, int(node[g]), dest[g]) is None


def test_merge_refuses_incomplete_or_foreign_shards(tmp_path: Path) -> None:
    for k in range(2):
        write_dataset(tmp_path / f"s{k}", generate_config(*BASE, f"shard={k}", "num_shards=2"))
    write_dataset(tmp_path / "other", generate_config(*BASE, "seed=5", "shard=1", "num_shards=2"))
    with pytest.raises(PantryError, match=r"shards \[1\] of 2 are missing"):
        merge_shards([tmp_path / "s0"], tmp_path / "m")
    with pytest.raises(PantryError, match="belongs to another dataset"):
        merge_shards([tmp_path / "s0", tmp_path / "other"], tmp_path / "m")
    with pytest.raises(PantryError, match="given twice"):
        merge_shards([tmp_path / "s0", tmp_path / "s0"], tmp_path / "m")
    # the digests their tasks reported (pantry.reproduce.on_ray): a shard replaced since is refused
    digests = [json.loads((tmp_path / f"s{k}" / keys.INFO_FILE).read_text())["sha256"] for k in range(2)]
    other = json.loads((tmp_path / "other" / keys.INFO_FILE).read_text())["sha256"]
    with pytest.raises(PantryError, match="not the one its task wrote"):
        merge_shards([tmp_path / "s0", tmp_path / "s1"], tmp_path / "m", expected=[digests[0], other])
    assert not (tmp_path / "m").exists()
    with pytest.raises(PantryError, match="2 digests given for 1 shards"):
        merge_shards([tmp_path / "s0"], tmp_path / "m", expected=digests)
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(PantryError, match="pantry did not write"):
        merge_shards([tmp_path / "s0", tmp_path / "s1"], tmp_path / "mine")
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
    assert not (tmp_path / "m").exists()
    # out= one of its own shards (or a folder above or inside one): the shard would be replaced
    before = {name: (tmp_path / "s1" / name).read_bytes() for name in FILES}
    for out in (tmp_path / "s1", tmp_path / "s1" / "inner"):
        with pytest.raises(PantryError, match="replace a shard it reads"):
            merge_shards([tmp_path / "s0", tmp_path / "s1"], out, overwrite=True)
    assert {name: (tmp_path / "s1" / name).read_bytes() for name in FILES} == before


def test_shard_bounds_are_checked() -> None:
    with pytest.raises(PantryError, match="num_shards must be between 1 and the dataset's 5 blocks"):
        generate_config(*BASE, "num_shards=6")
    with pytest.raises(PantryError, match="shard must be in"):
        generate_config(*BASE, "shard=2", "num_shards=2")


def test_reference_table_is_the_default_world() -> None:
    """The reference works on its own table; it must be the one the generator used."""
    world = generate_config(*BASE).world
    assert ref.RefTable() == ref.RefTable(
        world.width, world.depth, world.staging_depth, world.gripper_clearance
    )
    assert Table() == Scene([], np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3))).table
