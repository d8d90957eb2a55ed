"""The log's cached SceneUpdate encoder writes exactly the bytes of serialising `scene_update`."""

from __future__ import annotations

import numpy as np
import pytest

from pantry import keys
from pantry.rollout.logs.foxglove_scene import SceneEncoder, _arrow, _arrow_row, goals_update, scene_update
from pantry.rollout.logs.rollout_log import _json_bytes
from pantry.rollout.records import Move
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


def _awkward_episode() -> object:
    """Steps that stress the arithmetic of the batched encoder: signed zeros, a move of zero
    length, a move straight down -x, an object without probabilities or labels, revisits."""
    episode = synthetic_episode(4, n=4, steps=6)
    steps = episode.steps
    steps[0].poses[0] = [-0.0, 0.0, 0.0]
    steps[1].poses[2] = [0.3, -0.0, -0.0]
    steps[1].move = Move(2, keys.INTERMEDIATE, steps[1].poses[2])  # nowhere to go
    steps[2].move = Move(1, keys.TARGET, steps[2].poses[1] - [0.2, 0.0, 0.0])  # towards -x
    steps[3].probs, steps[3].labels = None, None
    steps[4].poses = steps[0].poses.copy()  # back to the first state
    return episode


@pytest.mark.parametrize("text", [False, True])
def test_a_batch_of_steps_encodes_as_each_step_alone(text: bool) -> None:
    """`encode_steps`, as the log writes an episode, against `scene_update` step by step."""
    rollout_like = synthetic_episode(5, n=6, steps=9)
    rollout_like.steps[-1].probs = None  # a rollout's final state: the expert's labels, no probabilities
    episodes = [
        synthetic_episode(0, n=5),
        _awkward_episode(),
        synthetic_episode(2, n=7, with_probs=False),
        rollout_like,
    ]
    encoder = SceneEncoder(text=text)
    shown_plain: set[str] = set()
    shown: frozenset[str] = frozenset()
    for e, episode in enumerate(episodes):
        times = [(e * 100 + t) * 1_000_000_000 + 3 * t for t in range(len(episode.steps))]
        split = len(episode.steps) // 2  # an episode may come in more than one batch
        first, shown = encoder.encode_steps(episode.header, episode.steps[:split], times[:split], shown)
        second, shown = encoder.encode_steps(episode.header, episode.steps[split:], times[split:], shown)
        for step, time_ns, data in zip(episode.steps, times, first + second, strict=True):
            plain, shown_plain = scene_update(episode.header, step, time_ns, shown_plain, text=text)
            assert data == _json_bytes(plain)
        assert shown == shown_plain


def test_the_goals_from_templates_are_the_plain_serialisation() -> None:
    encoder = SceneEncoder()
    episodes = [
        synthetic_episode(0, n=5),
        synthetic_episode(1, n=1),
        _awkward_episode(),
        synthetic_episode(2, n=7),
    ]
    episodes[2].header.goals[1] = [-0.0, 0.0, 1e-7]
    for k, episode in enumerate(episodes):
        time_ns = k * 1_000_000_000 + 11 * k
        goals = encoder.encode_goals(episode.header, time_ns)
        assert goals == _json_bytes(goals_update(episode.header, time_ns))
        steps, _ = encoder.encode_steps(episode.header, episode.steps, [time_ns] * len(episode.steps), set())
        assert steps[0] == _json_bytes(scene_update(episode.header, episode.steps[0], time_ns, set())[0])


def test_the_encoders_arrow_numbers_are_those_of_the_plain_arrow() -> None:
    rng = np.random.default_rng(0)
    tails = rng.uniform(-1, 1, (50, 3))
    heads = rng.uniform(-1, 1, (50, 3))
    heads[0] = tails[0]  # zero length
    heads[1] = tails[1] - [0.5, 0.0, 0.0]  # straight down -x
    heads[2] = tails[2] + [0.0, 1e-300, 0.0]  # a tiny length
    for tail, head in zip(tails, heads, strict=True):
        row = _arrow_row(*tail.tolist(), *head.tolist())
        assert _json_bytes(row) == _json_bytes(_arrow_numbers(tail, head))


def _arrow_numbers(tail: np.ndarray, head: np.ndarray) -> list[float]:
    arrow = _arrow(tail, head, (0.0, 0.0, 0.0, 1.0))
    position, orientation = arrow["pose"]["position"], arrow["pose"]["orientation"]
    return [*position.values(), *orientation.values(), arrow["shaft_length"], arrow["head_length"]]


def test_arrays_are_written_as_their_lists_and_non_finite_values_refused() -> None:
    rng = np.random.default_rng(1)
    values = rng.normal(size=(200, 3)) * 10.0 ** rng.integers(-12, 12, (200, 3))
    values[0] = [-0.0, 5e-324, 1e-7]
    assert _json_bytes({"a": values}) == _json_bytes({"a": values.tolist()})
    assert _json_bytes(np.arange(3, dtype=np.int8)) == b"[0,1,2]"
    values[5, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or infinity"):
        _json_bytes({"a": values})


def test_sizes_seen_in_earlier_episodes_give_the_same_scenes() -> None:
    """The encoder keeps size texts across episodes: a catalog's sizes come back in every episode."""
    catalog = np.array([[0.085, 0.085, 0.033], [0.035, 0.11, 0.089], [0.06, 0.158, 0.21]])
    encoder = SceneEncoder()
    shown: frozenset[str] = frozenset()
    for k in range(3):
        episode = synthetic_episode(10 + k, n=6, steps=3)
        episode.header.sizes[:] = catalog[np.random.default_rng(k).integers(0, 3, 6)]
        if k == 2:
            episode.header.sizes[0] = [0.5, 0.25, -0.0]  # one new size among known ones
        assert encoder.encode_goals(episode.header, k) == _json_bytes(goals_update(episode.header, k))
        scenes, shown = encoder.encode_steps(episode.header, episode.steps, [k] * 3, shown)
        plain: set[str] = set()
        for step, data in zip(episode.steps, scenes, strict=True):
            expected, plain = scene_update(episode.header, step, k, plain)
            assert data == _json_bytes(expected)
