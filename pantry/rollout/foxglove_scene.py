"""The 3D scene of a step as a `foxglove.SceneUpdate`, so a log opens in Foxglove's 3D panel.

The channel's schema is Foxglove's own JSON Schema of SceneUpdate (vendored from
foxglove-sdk in pantry/rollout/schemas/); we send cubes and arrows, and every other
primitive list empty. Colours per label code are shared with the Rerun replay.
"""

from __future__ import annotations

import json
import math
from collections.abc import Set as AbstractSet
from pathlib import Path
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

# The official JSON Schema of foxglove.SceneUpdate, copied unchanged from foxglove-sdk
# (schemas/jsonschema/SceneUpdate.json at commit ca8a1ced73b2, MIT licence): Foxglove
# and any MCAP tool then read our scene channel by the schema Foxglove itself publishes.
SCENE_SCHEMA_FILE = Path(__file__).with_name("schemas") / "foxglove.SceneUpdate.json"
SCENE_SCHEMA: dict[str, Any] = json.loads(SCENE_SCHEMA_FILE.read_text())
_UNUSED_PRIMITIVES = ("spheres", "cylinders", "lines", "triangles", "texts", "models")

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


TEXT_COLOR = (1.0, 1.0, 1.0, 1.0)
TEXT_LIFT = 0.02  # the label floats this far above the box's top face


def object_text(step: StepRecord, i: int, code: int | None) -> str:
    """The label Foxglove shows over object i: its class, the expert's, the probabilities."""
    parts = [f"{i} {'?' if code is None else keys.LABEL_NAMES[code]}"]
    if step.labels is not None and step.probs is not None:
        parts.append(f"expert {keys.LABEL_NAMES[int(step.labels[i])]}")
    if step.probs is not None:
        parts.append(" ".join(f"{name[0]} {step.probs[i, c]:.2f}" for c, name in enumerate(keys.LABEL_NAMES)))
    return " | ".join(parts)


def _object_entity(
    header: EpisodeHeader, step: StepRecord, i: int, code: int | None, stamp: dict[str, int]
) -> dict[str, Any]:
    """Object i as a cube in its class colour with a floating text label."""
    size = header.sizes[i]
    center = box_center(step.poses[i], size)
    cube = _cube(center, size, class_color(code))
    top = center + np.array([0.0, 0.0, size[2] / 2.0 + TEXT_LIFT])
    text = {
        "pose": {"position": _vec(top), "orientation": dict(_IDENTITY)},
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": _rgba(TEXT_COLOR),
        "text": object_text(step, i, code),
    }
    meta = [{"key": "type", "value": header.object_types[i]}]
    if code is not None:
        meta.append({"key": "class", "value": keys.LABEL_NAMES[code]})
    if step.labels is not None:
        meta.append({"key": "expert", "value": keys.LABEL_NAMES[int(step.labels[i])]})
    return _entity(f"object/{i}", stamp, cubes=[cube], texts=[text], metadata=meta)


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
        entities.append(_object_entity(header, step, i, code, stamp))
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
        self._objects: dict[tuple, str] = {}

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
        # The label text shows probabilities and the expert's label: both are in the key.
        probs = None if step.probs is None else step.probs[i].tobytes()
        label = None if step.labels is None else int(step.labels[i])
        key = (i, pose, code, probs, label)
        if key not in self._objects:
            self._objects[key] = self._tail(_object_entity(header, step, i, code, {"sec": 0, "nsec": 0}))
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
