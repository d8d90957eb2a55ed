"""Unseen worlds: variants built from the training world, and how much they change the labels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pantry import keys
from pantry.cli.app import compose_config, to_schema
from pantry.config import WorldConfig, variant_world
from pantry.dataset import read_tables, write_dataset
from pantry.errors import PantryError
from pantry.reproduce.worlds import relabelled
from tests.conftest import generate_config, world_config


def test_variants_change_only_what_they_name() -> None:
    base = world_config("ycb")
    cubes = variant_world(base, {"catalog": "cubes"})
    assert cubes.objects == world_config("cubes").objects
    assert dataclasses.replace(cubes, objects=base.objects) == base
    scaled = variant_world(base, {"size_scale": 2, "min_gap": 0.0})
    for name, size in base.objects.items():
        assert scaled.objects[name] == pytest.approx([2 * s for s in size])
    assert scaled.min_gap == 0.0 and scaled.gripper_clearance == base.gripper_clearance
    with pytest.raises(ValueError, match=r"\['colour'\] are not world keys"):
        variant_world(base, {"colour": "red"})
    with pytest.raises(ValueError, match="size_scale must be > 0"):
        variant_world(base, {"size_scale": 0})
    with pytest.raises(ValueError, match="max_levels must be >= 1"):
        variant_world(base, {"max_levels": 0})


def test_a_bad_variant_in_a_profile_is_one_line() -> None:
    overrides = ["profile=beyond_smoke", "+world_variants.x={tint: 1}"]
    with pytest.raises(PantryError, match=r"world_variants.x: \['tint'\] are not world keys"):
        to_schema(compose_config("reproduce", overrides))


@pytest.fixture(scope="module")
def single(tmp_path_factory) -> str:
    """States of one object each: the expert says `target` to every open one."""
    out = tmp_path_factory.mktemp("worlds") / "n1"
    write_dataset(out, generate_config("n_objects=1", "n_graphs=60", "seed=2"))
    return str(out)


def test_own_world_relabels_nothing_and_a_smaller_table_what_sticks_out(single) -> None:
    world = generate_config().world
    same = relabelled(single, world)
    assert same["relabelled_share"] == 0.0  # the generator's labels are the expert's, state by state
    assert same["label_share"] == same["training_label_share"]
    # On a 0.3 m wide table (0.3 m work area and 0.3 m strip deep) a goal whose footprint leaves
    # it is not a legal move (the strip counts as table): that lone object is `leave` there
    # instead of `target` (nothing blocks it, so never `intermediate`).
    small = dataclasses.replace(world, width=0.3, depth=0.3)
    nodes = read_tables(single)[0].to_pandas()
    half_x, half_y = nodes["size_x"] / 2, nodes["size_y"] / 2
    outside = (nodes["goal_x"] + half_x > 0.3) | (nodes["goal_y"] + half_y > 0.6)
    expected = float((outside & (nodes[keys.LABEL] == keys.TARGET)).mean())
    moved = relabelled(single, small)
    assert 0 < expected == pytest.approx(moved["relabelled_share"])
    assert moved["training_label_share"][keys.LEAVE] == pytest.approx(
        float(np.mean(nodes[keys.LABEL] == keys.LEAVE)) + expected
    )


def test_the_world_config_validates_like_any_world() -> None:
    with pytest.raises(ValueError, match="does not fit"):
        variant_world(WorldConfig(objects={"big": [0.5, 0.5, 0.1]}), {"width": 0.4})
