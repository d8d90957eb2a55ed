"""The JSON messages of the rollout log: their JSON Schemas and the record <-> dict mapping.

Every pantry topic carries JSON (message encoding `json`) described by a JSON Schema
(schema encoding `jsonschema`), so any MCAP tool can read the log without pantry.
`to_*` turn records into dicts for `json_bytes` (their arrays stay numpy arrays, which it
writes as the lists they hold); `*_from` turn decoded dicts back into records
and raise KeyError / TypeError / ValueError on a malformed message (the reader turns
those into a PantryError naming the file).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import orjson

from pantry import keys
from pantry.rollout.records import EpisodeHeader, Move, Outcome, StepArrays, StepRecord, Table

_DRAFT = "https://json-schema.org/draft/2020-12/schema"
_INT = {"type": "integer"}
_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
_POSES = {"type": "array", "items": _VEC3, "description": "one (x, y, z) per object"}
_EPISODE_STEP = {
    "episode": {**_INT, "description": "episode number within the file"},
    "step": {**_INT, "minimum": 0, "description": "state index within the episode"},
}


def _object_schema(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {
        "$schema": _DRAFT,
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": False,
    }


EPISODE_SCHEMA = _object_schema(
    keys.SCHEMA_EPISODE,
    "The start of an episode: objects, start and goal poses (x, y centre of the footprint, "
    "z bottom face; metres), the table.",
    {
        "episode": _INT,
        "seed": _INT,
        "n_objects": {**_INT, "minimum": 1},
        "policy": {"type": "string"},
        "object_types": {"type": "array", "items": {"type": "string"}},
        "sizes": {**_POSES, "description": "box extents (sx, sy, sz) per object"},
        "start": _POSES,
        "goals": _POSES,
        "table": {
            "type": "object",
            "properties": {
                name: {"type": "number", "exclusiveMinimum": 0}
                for name in ("width", "depth", "staging_depth")
            },
            "required": ["width", "depth", "staging_depth"],
            "additionalProperties": False,
        },
    },
)

_MOVE = {
    "type": "object",
    "description": "the move chosen in the state: object `node` to pose `dest`",
    "properties": {
        "node": {**_INT, "minimum": 0},
        "kind": {"enum": [keys.TARGET, keys.INTERMEDIATE]},
        "dest": _VEC3,
    },
    "required": ["node", "kind", "dest"],
    "additionalProperties": False,
}

STATE_SCHEMA = _object_schema(
    keys.SCHEMA_STATE,
    "One state of an episode, what the policy saw in it and the move it chose.",
    {
        **_EPISODE_STEP,
        "poses": _POSES,
        "labels": {
            "description": "the expert's label codes (0 target, 1 leave, 2 intermediate), if known",
            "oneOf": [
                {"type": "null"},
                {"type": "array", "items": {"type": "integer", "minimum": 0, "maximum": 2}},
            ],
        },
        "probs": {
            "description": "per object, the model's probabilities of the classes "
            + ", ".join(keys.LABEL_NAMES)
            + " (label-code order); null for a policy without a model",
            "oneOf": [
                {"type": "null"},
                {
                    "type": "array",
                    "items": {
                        "type": "array",
                        "items": {"type": "number"},
                        "minItems": keys.N_CLASSES,
                        "maxItems": keys.N_CLASSES,
                    },
                },
            ],
        },
        "move": {
            "description": "null in a state where nothing was moved",
            "oneOf": [{"type": "null"}, _MOVE],
        },
        "legal": {"type": "boolean", "description": "whether this step's move was legal"},
    },
)

OUTCOME_SCHEMA = _object_schema(
    keys.SCHEMA_OUTCOME,
    "How an episode ended.",
    {
        "episode": _INT,
        "success": {"type": "boolean"},
        "steps": {**_INT, "minimum": 0},
        "expert_steps": {**_INT, "minimum": 0},
        "illegal_moves": {**_INT, "minimum": 0},
        # the symbolic loop's reasons and the simulated loop's (an arm that failed, a box off its goal, ...)
        "reason": {"enum": [*keys.OUTCOME_REASONS, *keys.SIM_OUTCOME_REASONS]},
    },
)


def to_episode(header: EpisodeHeader) -> dict[str, Any]:
    t = header.table
    return {
        "episode": header.episode,
        "seed": header.seed,
        "n_objects": header.n_objects,
        "policy": header.policy,
        "object_types": list(header.object_types),
        "sizes": header.sizes,
        "start": header.start,
        "goals": header.goals,
        "table": {"width": t.width, "depth": t.depth, "staging_depth": t.staging_depth},
    }


def episode_from(msg: dict[str, Any]) -> EpisodeHeader:
    return EpisodeHeader(
        episode=msg["episode"],
        seed=msg["seed"],
        n_objects=msg["n_objects"],
        policy=msg["policy"],
        object_types=msg["object_types"],
        sizes=msg["sizes"],
        start=msg["start"],
        goals=msg["goals"],
        table=Table(**msg["table"]),
    )


def to_state(step: StepRecord) -> dict[str, Any]:
    m = step.move
    return {
        "episode": step.episode,
        "step": step.step,
        "poses": step.poses,
        "labels": step.labels,
        "probs": step.probs,
        "move": None if m is None else {"node": m.node, "kind": m.kind, "dest": m.dest},
        "legal": step.legal,
    }


def state_texts(steps: Sequence[StepRecord], arrays: StepArrays | None = None) -> list[bytes]:
    """`json_bytes(to_state(step))` of each of consecutive steps, with one check for NaN and infinity.

    orjson writes NaN and infinity as null, so `json_bytes` looks for a null in every
    message it writes and then for the value behind it; a state's text is 1.7 KB at
    n = 15, and that search alone cost a third of its formatting. Here the poses,
    probabilities and destinations of all the steps (`arrays`, stacked from `steps` if
    not given) are checked at once, in numpy, and each dict goes straight to orjson.
    """
    if not steps:
        return []
    arrays = arrays or StepArrays.of(steps)
    if not all(np.isfinite(values).all() for values in (arrays.poses, arrays.probs, arrays.dests)):
        raise ValueError("log message holds NaN or infinity, which JSON cannot carry")
    # One orjson call for the list of all the dicts (a tenth cheaper than one per step), cut
    # back into messages: inside a state a "}" is followed only by `,"legal"` or the end, so
    # `},{"episode":` occurs exactly between two states.
    text = orjson.dumps([to_state(step) for step in steps], option=orjson.OPT_SERIALIZE_NUMPY)
    parts = text[1:-1].split(_BETWEEN_STATES)
    if len(parts) == 1:
        return parts
    head, tail = b'{"episode":', len(parts) - 1
    return [parts[0] + b"}", *(head + part + b"}" for part in parts[1:tail]), head + parts[tail]]


_BETWEEN_STATES = b'},{"episode":'


def step_from(state: dict[str, Any]) -> StepRecord:
    """One StepRecord from its state message."""
    n = len(state["poses"])
    move = state["move"]
    return StepRecord(
        episode=state["episode"],
        step=state["step"],
        poses=np.array(state["poses"], dtype=np.float64).reshape(n, 3),
        labels=None if state["labels"] is None else state["labels"],
        probs=None if state["probs"] is None else state["probs"],
        move=None if move is None else Move(move["node"], move["kind"], move["dest"]),
        legal=state["legal"],
    )


def to_outcome(outcome: Outcome) -> dict[str, Any]:
    return {
        "episode": outcome.episode,
        "success": outcome.success,
        "steps": outcome.steps,
        "expert_steps": outcome.expert_steps,
        "illegal_moves": outcome.illegal_moves,
        "reason": outcome.reason,
    }


def outcome_from(msg: dict[str, Any]) -> Outcome:
    return Outcome(**msg)


def merge_format_1(step: StepRecord, topic: str, msg: dict[str, Any]) -> StepRecord:
    """`step` with the probabilities or the move of a format-1 log's own message for it."""
    if topic == keys.TOPIC_PROBS_V1:
        return dataclasses.replace(step, probs=msg["probs"])
    return dataclasses.replace(step, move=Move(msg["node"], msg["kind"], msg["dest"]))
