"""Training worlds drawn around a base world (pantry.dataset.varied)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pantry.dataset import write_dataset
from pantry.dataset.reader import read_info
from pantry.dataset.varied import WorldRanges, varied_datasets, varied_worlds
from tests.conftest import generate_config


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), count=st.integers(1, 12))
def test_drawn_worlds_lie_in_their_ranges_and_keep_the_rest(seed: int, count: int) -> None:
    base = generate_config("world=table_large").world
    r = WorldRanges()
    worlds = varied_worlds(base, count, seed)
    assert len(worlds) == count
    for w in worlds:
        # rounding to 4 decimals may step just past a bound: half a unit of the last place
        assert r.clearance[0] - 5e-5 <= w.gripper_clearance <= r.clearance[1] + 5e-5
        assert r.min_gap[0] - 5e-5 <= w.min_gap <= r.min_gap[1] + 5e-5
        assert base.width * r.table_scale[0] - 5e-4 <= w.width <= base.width * r.table_scale[1] + 5e-4
        assert w.width / w.depth == pytest.approx(base.width / base.depth, abs=0.01)  # one scale for both
        assert w.max_levels in r.max_levels and r.p_stack[0] - 5e-4 <= w.p_stack <= r.p_stack[1] + 5e-4
        assert (w.objects, w.staging_depth, w.grow_from) == (base.objects, base.staging_depth, base.grow_from)
        # profile=beyond's unseen worlds stay unseen: no min_gap 0, no stack of 5, no 0.6 or 1.2 m table
        assert w.min_gap > 0 and w.max_levels < 5 and 0.6 < w.width < 1.2


def test_a_world_depends_on_its_own_numbers_only() -> None:
    base = generate_config("world=table_large").world
    assert varied_worlds(base, 3, 7) == varied_worlds(base, 9, 7)[:3]
    assert varied_worlds(base, 3, 7) != varied_worlds(base, 3, 8)


def test_clearances_are_log_uniform() -> None:
    """The median of many draws sits at the geometric mean of the range, not the arithmetic one."""
    base = generate_config("world=table_large").world
    c = np.array([w.gripper_clearance for w in varied_worlds(base, 2000, 0)])
    low, high = WorldRanges().clearance
    assert np.median(c) == pytest.approx(math.sqrt(low * high), rel=0.06)


def test_datasets_split_the_states_and_lead_with_the_base_world(tmp_path) -> None:
    cfg = generate_config("world=table_large")
    configs = varied_datasets(cfg.world, cfg.expert, [2, 3], 10, 4, 5, str(tmp_path), base_share=1)
    assert [c.out for c in configs[:5]] == [f"{tmp_path}/n2_w{i}" for i in range(4)] + [f"{tmp_path}/n3_w0"]
    assert [c.n_graphs for c in configs[:4]] == [3, 3, 2, 2]  # 10 states over 4 worlds
    assert configs[0].world == cfg.world and configs[4].world == cfg.world
    assert all(c.world != cfg.world for c in configs[1:4])
    assert len({c.seed for c in configs}) == len(configs)
    write_dataset(configs[1].out, configs[1])  # a drawn world generates, and records itself
    recorded = read_info(configs[1].out)["config"]["world"]
    assert recorded["gripper_clearance"] == configs[1].world.gripper_clearance
    with pytest.raises(ValueError, match="base_share"):
        varied_datasets(cfg.world, cfg.expert, [2], 10, 2, 0, str(tmp_path), base_share=3)


def test_bad_ranges_are_refused() -> None:
    with pytest.raises(ValueError, match="clearance"):
        WorldRanges(clearance=(0.0, 0.1))
    with pytest.raises(ValueError, match="max_levels"):
        WorldRanges(max_levels=())


def test_the_learned_worlds_experiment_names_the_datasets_the_script_writes() -> None:
    """conf/experiment/learned_worlds.yaml lists what `scripts/varied_data.py datasets/learned_worlds
    20000 8 2` generates, table_large's own dataset first (a run's world is its first dataset's)."""
    from pantry.cli.app import compose_config, to_schema

    train = to_schema(compose_config("train", ["experiment=learned_worlds"]))
    cfg = generate_config("world=table_large")
    configs = varied_datasets(
        cfg.world, cfg.expert, list(range(1, 11)), 20000, 8, 0, "datasets/learned_worlds", 2
    )
    assert train.data == [c.out for c in configs]
    assert configs[0].world == cfg.world and sum(c.n_graphs for c in configs) == 200_000
    assert train.model.name == "learned" and train.intermediate_smoothing > 0
