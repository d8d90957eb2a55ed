"""Format-1 rollout logs (before probabilities and moves moved into the state message) still read.

The format-1 file here is written by hand with mcap's own writer, message by message as
pantry wrote them then: a state without `probs` and `move`, then `/pantry/probs` for a
model policy, then `/pantry/move` for a step that moved something.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.writer import Writer

from pantry import keys
from pantry.errors import PantryError
from pantry.rollout.logs import messages as msgs
from pantry.rollout.logs.rollout_log import read_rollout_log
from pantry.rollout.records import Episode
from tests.rollout.test_log import synthetic_episode


def _json(obj) -> bytes:
    return json.dumps(obj, default=lambda a: a.tolist()).encode()


TOPICS = {  # format 1's topics and schema names
    keys.TOPIC_EPISODE: keys.SCHEMA_EPISODE,
    keys.TOPIC_STATE: keys.SCHEMA_STATE,
    "/pantry/probs": "pantry.Probs",
    "/pantry/move": "pantry.Move",
    keys.TOPIC_OUTCOME: keys.SCHEMA_OUTCOME,
}


def write_messages(path: Path, messages: list[tuple[str, dict]], version: str = "1") -> Path:
    """An MCAP file of `messages` (topic, JSON object) in order, one log time each."""
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.add_metadata(keys.LOG_FORMAT_METADATA, {"format_version": version})
        writer.add_metadata(keys.LOG_METADATA, {"git_commit": "0ld"})
        channels = {
            topic: writer.register_channel(topic, "json", writer.register_schema(schema, "jsonschema", b"{}"))
            for topic, schema in TOPICS.items()
        }
        for t, (topic, message) in enumerate(messages, start=1):
            writer.add_message(channels[topic], log_time=t, data=_json(message), publish_time=t)
        writer.finish()
    return path


def format_1_messages(episodes: list[Episode]) -> list[tuple[str, dict]]:
    """The messages pantry's format-1 writer logged for `episodes`, in its order."""
    out = []
    for e in episodes:
        out.append((keys.TOPIC_EPISODE, msgs.to_episode(e.header)))
        for s in e.steps:
            where = {"episode": s.episode, "step": s.step}
            out.append((keys.TOPIC_STATE, {**where, "poses": s.poses, "labels": s.labels, "legal": s.legal}))
            if s.probs is not None:
                out.append(("/pantry/probs", {**where, "classes": list(keys.LABEL_NAMES), "probs": s.probs}))
            if s.move is not None:
                m = s.move
                out.append(("/pantry/move", {**where, "node": m.node, "kind": m.kind, "dest": m.dest}))
        out.append((keys.TOPIC_OUTCOME, msgs.to_outcome(e.outcome)))
    return out


def test_a_format_1_log_reads_back_with_its_probabilities_and_moves(tmp_path: Path) -> None:
    episodes = [synthetic_episode(0), synthetic_episode(1, n=3, with_probs=False)]
    log = read_rollout_log(write_messages(tmp_path / "old.mcap", format_1_messages(episodes)))
    assert log.episodes == episodes
    assert log.episodes[0].steps[0].probs is not None and log.episodes[0].steps[0].move is not None
    assert log.episodes[1].steps[0].probs is None and log.episodes[0].steps[-1].move is None


def test_an_unknown_format_is_refused_in_one_line(tmp_path: Path) -> None:
    path = write_messages(tmp_path / "new.mcap", format_1_messages([synthetic_episode(0)]), version="9")
    with pytest.raises(PantryError, match="format version '9', this pantry reads versions 1, 2") as err:
        read_rollout_log(path)
    assert "\n" not in str(err.value)


def test_a_format_1_move_must_follow_its_own_state(tmp_path: Path) -> None:
    episode = synthetic_episode(0)
    header, state = format_1_messages([episode])[:2]  # the episode, then step 0's state
    move = {"episode": 0, "step": 4, "node": 0, "kind": keys.TARGET, "dest": [0.1, 0.1, 0.0]}  # step 4's
    messages = [header, state, ("/pantry/move", move)]
    with pytest.raises(PantryError, match="does not follow its step's state"):
        read_rollout_log(write_messages(tmp_path / "mismatch.mcap", messages))
