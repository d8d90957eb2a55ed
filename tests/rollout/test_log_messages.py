"""The state messages written for a batch of steps at once, against each step's dict."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pantry import keys
from pantry.rollout.logs.foxglove_scene import json_bytes
from pantry.rollout.logs.messages import state_texts, step_from, to_state
from pantry.rollout.records import Move, StepArrays
from tests.rollout.test_log import synthetic_episode


def _awkward_steps() -> list:
    """Signed zeros, tiny and huge magnitudes, a step with neither labels nor probabilities,
    an illegal move, the final state without a move."""
    steps = synthetic_episode(5, n=4, steps=6).steps
    steps[0].poses[0] = [-0.0, 5e-324, 1e-7]
    steps[1].poses[2] = [1e300, -0.0, 0.25]
    steps[1].move = Move(2, keys.INTERMEDIATE, [-0.0, 1e-12, 0.0])
    steps[3].probs, steps[3].labels = None, None
    return steps


@pytest.mark.parametrize("with_probs", [True, False])
def test_a_batch_of_states_is_each_state_serialised_alone(with_probs: bool) -> None:
    for steps in (synthetic_episode(0, n=5, with_probs=with_probs).steps, _awkward_steps()):
        texts = state_texts(steps)
        assert texts == [json_bytes(to_state(step)) for step in steps]
        for text, step in zip(texts, steps, strict=True):
            m = step.move
            plain = {  # the message built with the standard library's types only
                "episode": step.episode,
                "step": step.step,
                "poses": step.poses.tolist(),
                "labels": None if step.labels is None else step.labels.tolist(),
                "probs": None if step.probs is None else step.probs.tolist(),
                "move": None if m is None else {"node": m.node, "kind": m.kind, "dest": m.dest.tolist()},
                "legal": step.legal,
            }
            assert json.loads(text) == plain
            assert step_from(json.loads(text)) == step
    for k in (1, 2):  # a simulated rollout writes its steps one at a time
        assert state_texts(steps[:k]) == [json_bytes(to_state(step)) for step in steps[:k]]
    assert state_texts([]) == []


@pytest.mark.parametrize("where", ["poses", "probs", "dest"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_a_batch_with_nan_or_infinity_is_refused(where: str, value: float) -> None:
    steps = synthetic_episode(1, n=3).steps
    target = {"poses": steps[2].poses, "probs": steps[4].probs, "dest": steps[1].move.dest}[where]
    target.flat[1] = value
    with pytest.raises(ValueError, match="NaN or infinity"):
        state_texts(steps)


def test_step_arrays_stack_each_steps_arrays_in_step_order() -> None:
    steps = _awkward_steps()
    arrays = StepArrays.of(steps)
    assert np.array_equal(arrays.poses, np.stack([step.poses for step in steps]))
    assert arrays.predicted == [t for t, step in enumerate(steps) if step.probs is not None]
    assert np.array_equal(arrays.probs, np.stack([steps[t].probs for t in arrays.predicted]))
    assert arrays.moving == [t for t, step in enumerate(steps) if step.move is not None] == [0, 1, 2, 3, 4]
    assert np.array_equal(arrays.dests, np.stack([steps[t].move.dest for t in arrays.moving]))
    bare = StepArrays.of(synthetic_episode(2, n=3, steps=1, with_probs=False).steps)
    assert bare.probs.shape == (0, 3, keys.N_CLASSES) and bare.dests.shape == (0, 3)
