"""The reference generator's scenes obey DESIGN.md section 2, as pantry's world judges them."""

from __future__ import annotations

import random

import numpy as np

from pantry.world import Scene, Table, configuration_violation
from tests import reference as ref
from tests.reference.generator import RefWorld


def test_reference_scenes_are_valid_and_nobody_is_surrounded() -> None:
    rng = random.Random(7)
    world = RefWorld()
    for n in (1, 5, 12):
        types, state = ref.sample_scene(rng, n, world)
        for poses in (state.pos, state.goal):
            assert configuration_violation(np.array(state.sizes), np.array(poses), Table()) is None
            scene = Scene(types, state.sizes, poses, state.goal, Table())
            assert not scene.surrounded().any()
            assert all(y + s[1] / 2 <= world.table.depth + 1e-9 for (_, y, _), s in zip(poses, state.sizes))


def test_reference_dataset_has_the_requested_states_and_short_episodes() -> None:
    data = ref.generate(n_objects=4, n_graphs=25, seed=3)
    assert len(data.states) == 25
    by_episode: dict[int, int] = {}
    for s in data.states:
        by_episode[s["episode"]] = by_episode.get(s["episode"], 0) + 1
        node, kind, _ = s["move"]
        assert s["labels"][node] == kind
    assert max(by_episode.values()) <= 2 * 4
    assert ref.generate(n_objects=4, n_graphs=25, seed=3).states == data.states  # seeded
