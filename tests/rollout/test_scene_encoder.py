"""The log's cached SceneUpdate encoder writes exactly the bytes of serialising `scene_update`."""

from __future__ import annotations

import numpy as np
import pytest

from pantry.rollout.foxglove_scene import SceneEncoder, scene_update
from pantry.rollout.log import _json_bytes
from tests.rollout.test_log import synthetic_episode


@pytest.mark.parametrize("text", [False, True])
def test_encoder_bytes_equal_the_plain_serialisation(text: bool) -> None:
    encoder = SceneEncoder(text=text)
    shown_plain: set[str] = set()
    shown_cached: set[str] = set()
    episodes = [
        synthetic_episode(0, n=5),
        synthetic_episode(1, n=3, with_probs=False),
        synthetic_episode(2, n=7),
    ]
    tick = 0
    for episode in episodes:
        for step in [*episode.steps, *episode.steps[::-1]]:  # revisited states hit the cache
            time_ns = tick * 1_000_000_000 + 7 * tick  # a nanosecond part too
            plain, shown_plain = scene_update(episode.header, step, time_ns, shown_plain, text=text)
            cached, shown_cached = encoder.encode(episode.header, step, time_ns, shown_cached)
            assert cached == _json_bytes(plain)
            assert shown_cached == shown_plain
            tick += 1


@pytest.mark.parametrize("text", [False, True])
def test_an_object_that_moves_or_changes_class_is_encoded_afresh(text: bool) -> None:
    episode = synthetic_episode(3, n=4)
    encoder = SceneEncoder(text=text)
    step = episode.steps[0]
    first, _ = encoder.encode(episode.header, step, 0, set())
    step.poses[1] += np.array([0.01, 0.0, 0.0])
    if step.probs is not None:
        step.probs[2] = step.probs[2][::-1]
    second, _ = encoder.encode(episode.header, step, 0, set())
    assert second != first
    assert second == _json_bytes(scene_update(episode.header, step, 0, set(), text=text)[0])
