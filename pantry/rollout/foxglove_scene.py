"""The 3D scene of a step as a `foxglove.SceneUpdate`, so a log opens in Foxglove's 3D panel.

The schema below is a JSON Schema of Foxglove's SceneUpdate message
(https://docs.foxglove.dev/docs/visualization/message-schemas/scene-update): the
SceneEntity fields, with CubePrimitive and ArrowPrimitive described in full because
those are the primitives we send; the other primitive lists are always empty here.
Colours per label code are shared with the Rerun replay.
"""

from __future__ import annotations

import math
from collections.abc import Set as AbstractSet
from typing import Any

import numpy as np
import orjson

from pantry import keys
from pantry.rollout.records import EpisodeHeader, StepRecord, Table

# RGBA in [0, 1], indexed by label code: target, leave, intermediate.
LABEL_COLORS = ((0.20, 0.70, 0.30, 1.0), (0.45, 0.55, 0.75, 1.0), (0.95, 0.55, 0.10, 1.0))
UNLABELLED_COLOR = (0.70, 0.70, 0.70, 1.0)
GOAL_COLOR = (0.90, 0.90, 0.95, 0.20)
TABLE_COLOR = (0.76, 0.65, 0.50, 1.0)
STAGING_COLOR = (0.60, 0.52, 0.42, 1.0)
ILLEGAL_COLOR = (0.90, 0.10, 0.10, 1.0)
TABLE_THICKNESS = 0.01  # drawn just below z = 0 so boxes stand on it

_NUM = {"type": "number"}
_VECTOR3 = {
    "title": "foxglove.Vector3",
    "type": "object",
    "properties": {"x": _NUM, "y": _NUM, "z": _NUM},
}
_QUATERNION = {
    "title": "foxglove.Quaternion",
    "type": "object",
    "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM},
}
_POSE = {
    "title": "foxglove.Pose",
    "type": "object",
    "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
}
_COLOR = {
    "title": "foxglove.Color",
    "type": "object",
    "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM},
}
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_DURATION = {
    "type": "object",
    "title": "duration",
    "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_CUBE = {
    "title": "foxglove.CubePrimitive",
    "description": "A primitive representing a cube or rectangular prism",
    "type": "object",
    "properties": {"pose": _POSE, "size": _VECTOR3, "color": _COLOR},
}
_ARROW = {
    "title": "foxglove.ArrowPrimitive",
    "description": "A primitive representing an arrow",
    "type": "object",
    "properties": {
        "pose": _POSE,
        "shaft_length": _NUM,
        "shaft_diameter": _NUM,
        "head_length": _NUM,
        "head_diameter": _NUM,
        "color": _COLOR,
    },
}
_UNUSED_PRIMITIVES = ("spheres", "cylinders", "lines", "triangles", "texts", "models")
_ENTITY = {
    "title": "foxglove.SceneEntity",
    "description": "A visual element in a 3D scene",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _DURATION,
        "frame_locked": {"type": "boolean"},
        "metadata": {
            "type": "array",
            "items": {
                "title": "foxglove.KeyValuePair",
                "type": "object",
                "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
            },
        },
        "arrows": {"type": "array", "items": _ARROW},
        "cubes": {"type": "array", "items": _CUBE},
        **{name: {"type": "array", "items": {"type": "object"}} for name in _UNUSED_PRIMITIVES},
    },
}
_DELETION = {
    "title": "foxglove.SceneEntityDeletion",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "type": {
            "title": "foxglove.SceneEntityDeletionType",
            "oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}],
        },
        "id": {"type": "string"},
    },
}
SCENE_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": keys.SCHEMA_SCENE,
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": _DELETION},
        "entities": {"type": "array", "items": _ENTITY},
    },
}

_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def box_center(pose: np.ndarray, size: np.ndarray) -> np.ndarray:
    """The centre of an axis-aligned box from its pose (footprint centre, bottom z)."""
    return np.array([pose[0], pose[1], pose[2] + size[2] / 2.0])


def class_color(code: int | None) -> tuple[float, float, float, float]:
    """The display colour of a label code (None: not labelled)."""
    return UNLABELLED_COLOR if code is None else LABEL_COLORS[int(code)]


def table_boxes(table: Table) -> list[tuple[str, np.ndarray, np.ndarray, tuple]]:
    """(name, centre, size, colour) of the work area and of the staging strip behind it."""
    z = -TABLE_THICKNESS / 2.0
    work = np.array([table.width / 2.0, table.depth / 2.0, z])
    staging = np.array([table.width / 2.0, table.depth + table.staging_depth / 2.0, z])
    return [
        ("table", work, np.array([table.width, table.depth, TABLE_THICKNESS]), TABLE_COLOR),
        (
            "staging",
            staging,
            np.array([table.width, table.staging_depth, TABLE_THICKNESS]),
            STAGING_COLOR,
        ),
    ]


def _vec(v: np.ndarray) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _rgba(c: tuple) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def _cube(center: np.ndarray, size: np.ndarray, color: tuple) -> dict[str, Any]:
    return {
        "pose": {"position": _vec(center), "orientation": dict(_IDENTITY)},
        "size": _vec(size),
        "color": _rgba(color),
    }


def _x_to(direction: np.ndarray) -> dict[str, float]:
    """The quaternion turning +x (Foxglove's arrow axis) onto the unit vector `direction`."""
    x, y, z = direction
    if x < -1.0 + 1e-12:  # opposite: any half turn about an axis orthogonal to x
        return {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    q = np.array([0.0, -z, y, 1.0 + x])
    q /= np.linalg.norm(q)
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def _arrow(tail: np.ndarray, head: np.ndarray, color: tuple) -> dict[str, Any]:
    delta = head - tail
    length = float(np.linalg.norm(delta))
    head_length = min(0.03, 0.5 * length)
    direction = delta / length if length > 0 else np.array([1.0, 0.0, 0.0])
    return {
        "pose": {"position": _vec(tail), "orientation": _x_to(direction)},
        "shaft_length": length - head_length,
        "shaft_diameter": 0.006,
        "head_length": head_length,
        "head_diameter": 0.015,
        "color": _rgba(color),
    }


def _entity(entity_id: str, stamp: dict[str, int], **primitives: list) -> dict[str, Any]:
    entity = {
        "timestamp": stamp,
        "frame_id": keys.SCENE_FRAME_ID,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},  # until replaced or deleted
        "frame_locked": False,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        **{name: [] for name in _UNUSED_PRIMITIVES},
    }
    entity.update(primitives)
    return entity


def scene_update(
    header: EpisodeHeader, step: StepRecord, time_ns: int, shown: set[str]
) -> tuple[dict[str, Any], set[str]]:
    """The SceneUpdate of one step, and the entity ids it shows.

    Entities are replaced by id; `shown` (the ids of the previous update) lets us
    delete what is no longer there, e.g. objects of a bigger previous episode or the
    arrow of the previous step.
    """
    stamp = {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}
    sizes = header.sizes
    classes = step.classes
    entities = [
        _entity(name, stamp, cubes=[_cube(center, size, color)])
        for name, center, size, color in table_boxes(header.table)
    ]
    for i in range(header.n_objects):
        code = None if classes is None else int(classes[i])
        cube = _cube(box_center(step.poses[i], sizes[i]), sizes[i], class_color(code))
        meta = [{"key": "type", "value": header.object_types[i]}]
        if code is not None:
            meta.append({"key": "class", "value": keys.LABEL_NAMES[code]})
        entities.append(_entity(f"object/{i}", stamp, cubes=[cube], metadata=meta))
        goal = _cube(box_center(header.goals[i], sizes[i]), sizes[i], GOAL_COLOR)
        entities.append(_entity(f"goal/{i}", stamp, cubes=[goal]))
    if step.move is not None:
        m = step.move
        tail = box_center(step.poses[m.node], sizes[m.node])
        head = box_center(m.dest, sizes[m.node])
        color = LABEL_COLORS[m.kind] if step.legal else ILLEGAL_COLOR
        entities.append(_entity("move", stamp, arrows=[_arrow(tail, head, color)]))
    ids = {e["id"] for e in entities}
    deletions = [{"timestamp": stamp, "type": 0, "id": gone} for gone in sorted(shown - ids)]
    return {"deletions": deletions, "entities": entities}, ids


def json_text(obj: Any) -> str:
    """Compact JSON of a log message (orjson: the log's hot path formats thousands of floats).

    NaN and infinity are not JSON, and orjson would write them as null: a policy or
    pose producing them is a bug worth failing on, so they are refused here.
    """
    text = orjson.dumps(obj).decode()
    if "null" in text and _has_non_finite(obj):
        raise ValueError("log message holds NaN or infinity, which JSON cannot carry")
    return text


def _has_non_finite(obj: Any) -> bool:
    if isinstance(obj, float):
        return not math.isfinite(obj)
    if isinstance(obj, dict):
        return any(_has_non_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return any(_has_non_finite(v) for v in obj)
    return False


class SceneEncoder:
    """`scene_update` already serialised, reusing the text of every entity that did not change.

    The log stores JSON as compact `json_text(msg)`, which is
    compositional: a list's text is its items' texts joined by commas. Within an
    episode the table, the staging strip and the goals never change, and an object
    only when it moves or changes class, so each entity's text is kept and only
    its timestamp (the first key) is written afresh. The bytes equal those of
    serialising `scene_update`'s message (tests compare them); a step costs a
    fraction of building and encoding the whole scene (benchmarks/rollout.py).
    """

    def __init__(self) -> None:
        self._header: EpisodeHeader | None = None
        self._static: list[str] = []  # the text after the timestamp: table and staging strip
        self._goals: list[str] = []
        self._ids: frozenset[str] = frozenset()  # what an update shows, without and with the arrow
        self._ids_with_move: frozenset[str] = frozenset()
        self._objects: dict[tuple[int, bytes, int | None], str] = {}

    _dumps = staticmethod(lambda obj: json_text(obj))

    def _tail(self, entity: dict[str, Any]) -> str:
        """An entity's text after `{"timestamp":<stamp>` (its first key)."""
        text = self._dumps(entity)
        return text[len('{"timestamp":') + len(self._dumps(entity["timestamp"])) :]

    def _start(self, header: EpisodeHeader) -> None:
        self._header, self._objects = header, {}
        n = header.n_objects
        self._ids = frozenset(
            ["table", "staging", *(f"object/{i}" for i in range(n)), *(f"goal/{i}" for i in range(n))]
        )
        self._ids_with_move = self._ids | {"move"}
        stamp = {"sec": 0, "nsec": 0}
        self._static = [
            self._tail(_entity(name, stamp, cubes=[_cube(center, size, color)]))
            for name, center, size, color in table_boxes(header.table)
        ]
        self._goals = [
            self._tail(
                _entity(
                    f"goal/{i}",
                    stamp,
                    cubes=[_cube(box_center(header.goals[i], header.sizes[i]), header.sizes[i], GOAL_COLOR)],
                )
            )
            for i in range(header.n_objects)
        ]

    def _object(self, header: EpisodeHeader, step: StepRecord, i: int, pose: bytes, code: int | None) -> str:
        key = (i, pose, code)
        if key not in self._objects:
            sizes = header.sizes
            cube = _cube(box_center(step.poses[i], sizes[i]), sizes[i], class_color(code))
            meta = [{"key": "type", "value": header.object_types[i]}]
            if code is not None:
                meta.append({"key": "class", "value": keys.LABEL_NAMES[code]})
            entity = _entity(f"object/{i}", {"sec": 0, "nsec": 0}, cubes=[cube], metadata=meta)
            self._objects[key] = self._tail(entity)
        return self._objects[key]

    def encode(
        self, header: EpisodeHeader, step: StepRecord, time_ns: int, shown: AbstractSet[str]
    ) -> tuple[bytes, frozenset[str]]:
        """The serialised SceneUpdate of one step (as `scene_update`), and the ids it shows."""
        if header is not self._header:
            self._start(header)
        stamp = {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}
        head = f'{{"timestamp":{{"sec":{stamp["sec"]},"nsec":{stamp["nsec"]}}}'  # = _dumps(stamp)
        classes = step.classes
        n = header.n_objects
        codes = [None] * n if classes is None else classes.tolist()
        raw, width = step.poses.tobytes(), step.poses.itemsize * 3  # one row's bytes: the cache key
        tails = list(self._static)
        for i, code in enumerate(codes):
            tails.append(self._object(header, step, i, raw[i * width : (i + 1) * width], code))
            tails.append(self._goals[i])
        texts = [head + ("," + head).join(tails)]  # every entity starts with its timestamp
        ids = self._ids
        if step.move is not None:
            m, sizes = step.move, header.sizes
            tail = box_center(step.poses[m.node], sizes[m.node])
            tip = box_center(m.dest, sizes[m.node])
            color = LABEL_COLORS[m.kind] if step.legal else ILLEGAL_COLOR
            texts.append(self._dumps(_entity("move", stamp, arrows=[_arrow(tail, tip, color)])))
            ids = self._ids_with_move
        gone = shown - ids
        deletions = [{"timestamp": stamp, "type": 0, "id": name} for name in sorted(gone)]
        text = '{"deletions":' + (self._dumps(deletions) if gone else "[]")
        text += ',"entities":[' + ",".join(texts) + "]}"
        return text.encode(), ids
