"""world=table_large: the work area grows with the object count, so large scenes sample."""

from __future__ import annotations

import numpy as np
import pytest

from pantry.cli.app import compose_config, to_schema
from pantry.world import sample_scene
from pantry.world.geometry import TOL


def world(option: str):
    return to_schema(compose_config("generate", [f"world={option}", "progress=false"])).world


@pytest.mark.parametrize("n", [20, 50, 100])
def test_large_scenes_sample_inside_the_grown_table(n: int) -> None:
    large = world("table_large")
    scene = sample_scene(np.random.default_rng([7, n]), n, large)
    scale = np.sqrt(n / large.grow_from)
    assert scene.table.width == pytest.approx(0.8 * scale) and scene.table.depth == pytest.approx(0.6 * scale)
    for poses in (scene.pos, scene.goal):
        half = scene.sizes[:, :2] / 2
        assert (poses[:, :2] - half >= -TOL).all()
        assert (poses[:, 0] + half[:, 0] <= scene.table.width + TOL).all()
        assert (poses[:, 1] + half[:, 1] <= scene.table.depth + TOL).all()


def test_up_to_grow_from_it_is_the_papers_table() -> None:
    large, paper = world("table_large"), world("table")
    for n in (1, 5, 10):
        a = sample_scene(np.random.default_rng(n), n, large)
        b = sample_scene(np.random.default_rng(n), n, paper)
        assert np.array_equal(a.pos, b.pos) and np.array_equal(a.goal, b.goal)
        assert (a.table.width, a.table.depth) == (0.8, 0.6)
