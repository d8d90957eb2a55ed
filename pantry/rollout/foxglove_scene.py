"""The 3D scene of a step as a `foxglove.SceneUpdate`, so a log opens in Foxglove's 3D panel.

The channel's schema is Foxglove's own JSON Schema of SceneUpdate (vendored from
foxglove-sdk in pantry/rollout/schemas/); we send cubes and arrows, and every other
primitive list empty. Colours per label code are shared with the Rerun replay.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Sequence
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


def _x_to(direction: tuple[float, float, float]) -> dict[str, float]:
    """The quaternion turning +x (Foxglove's arrow axis) onto the unit vector `direction`."""
    x, y, z = direction
    if x < -1.0 + 1e-12:  # opposite: any half turn about an axis orthogonal to x
        return {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    w = 1.0 + x
    norm = math.sqrt(z * z + y * y + w * w)  # plain floats: a 3-vector is no work for numpy
    return {"x": 0.0 / norm, "y": -z / norm, "z": y / norm, "w": w / norm}


def _arrow(tail: Sequence[float], head: Sequence[float], color: tuple) -> dict[str, Any]:
    tx, ty, tz = (float(v) for v in tail)
    dx, dy, dz = float(head[0]) - tx, float(head[1]) - ty, float(head[2]) - tz
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    head_length = min(0.03, 0.5 * length)
    direction = (dx / length, dy / length, dz / length) if length > 0 else (1.0, 0.0, 0.0)
    return {
        "pose": {"position": {"x": tx, "y": ty, "z": tz}, "orientation": _x_to(direction)},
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

# Entity ids: the step's scene (on keys.TOPIC_SCENE) and the episode's fixed one (keys.TOPIC_SCENE_GOALS).
OBJECTS, LABELS, MOVE = "objects", "labels", "move"
TABLE, STAGING, GOALS = "table", "staging", "goals"


def object_text(step: StepRecord, i: int, code: int | None) -> str:
    """The label Foxglove shows over object i: its class, the expert's, the probabilities."""
    parts = [f"{i} {'?' if code is None else keys.LABEL_NAMES[code]}"]
    if step.labels is not None and step.probs is not None:
        parts.append(f"expert {keys.LABEL_NAMES[int(step.labels[i])]}")
    if step.probs is not None:
        parts.append(" ".join(f"{name[0]} {step.probs[i, c]:.2f}" for c, name in enumerate(keys.LABEL_NAMES)))
    return " | ".join(parts)


def _label(top: Any, text: Any) -> dict[str, Any]:
    """A text primitive floating at `top` (also filled with placeholders: `SceneEncoder` templates)."""
    return {
        "pose": {"position": top, "orientation": dict(_IDENTITY)},
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": _rgba(TEXT_COLOR),
        "text": text,
    }


def _stamp(time_ns: int) -> dict[str, int]:
    return {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}


def goals_update(header: EpisodeHeader, time_ns: int) -> dict[str, Any]:
    """The SceneUpdate of what stays put for an episode: the table, the staging strip, the goals.

    One message per episode, on its own topic: Foxglove keeps the latest message of
    every topic when it seeks, so the goals stay in view at any step without being
    sent again with each one. The goal boxes are one entity (faint cubes in object
    order) whose metadata gives each object's type; replacing it each episode also
    removes the goals of a larger previous episode.
    """
    stamp = _stamp(time_ns)
    entities = [
        _entity(name, stamp, cubes=[_cube(center, size, color)])
        for name, center, size, color in table_boxes(header.table)
    ]
    goals = [
        _cube(box_center(header.goals[i], header.sizes[i]), header.sizes[i], GOAL_COLOR)
        for i in range(header.n_objects)
    ]
    types = [{"key": f"object/{i}", "value": t} for i, t in enumerate(header.object_types)]
    entities.append(_entity(GOALS, stamp, cubes=goals, metadata=types))
    return {"deletions": [], "entities": entities}


def scene_update(
    header: EpisodeHeader, step: StepRecord, time_ns: int, shown: AbstractSet[str], text: bool = False
) -> tuple[dict[str, Any], set[str]]:
    """The SceneUpdate of one step, and the entity ids it shows.

    The objects are one entity, a cube per object in its class colour, in object
    order; the move is an arrow from the object to its destination; with `text`,
    a label over each object gives its class, the expert's and the probabilities
    (`object_text`). Every update replaces the objects whole, so a seek shows the
    state of that step. `shown` (the ids of the previous update) lets us delete
    what is no longer there: the arrow of the previous step.
    """
    stamp = _stamp(time_ns)
    sizes = header.sizes
    classes = step.classes
    codes = [None if classes is None else int(classes[i]) for i in range(header.n_objects)]
    cubes = [
        _cube(box_center(step.poses[i], sizes[i]), sizes[i], class_color(code))
        for i, code in enumerate(codes)
    ]
    entities = [_entity(OBJECTS, stamp, cubes=cubes)]
    if text:
        labels = []
        for i, code in enumerate(codes):
            top = box_center(step.poses[i], sizes[i]) + np.array([0.0, 0.0, sizes[i][2] / 2.0 + TEXT_LIFT])
            labels.append(_label(_vec(top), object_text(step, i, code)))
        entities.append(_entity(LABELS, stamp, texts=labels))
    if step.move is not None:
        m = step.move
        tail = box_center(step.poses[m.node], sizes[m.node])
        head = box_center(m.dest, sizes[m.node])
        color = LABEL_COLORS[m.kind] if step.legal else ILLEGAL_COLOR
        entities.append(_entity(MOVE, stamp, arrows=[_arrow(tail, head, color)]))
    ids = {e["id"] for e in entities}
    deletions = [{"timestamp": stamp, "type": 0, "id": gone} for gone in sorted(shown - ids)]
    return {"deletions": deletions, "entities": entities}, ids


def json_text(obj: Any) -> str:
    """Compact JSON of a log message (orjson: the log's hot path formats thousands of floats).

    NaN and infinity are not JSON, and orjson would write them as null: a policy or
    pose producing them is a bug worth failing on, so they are refused here.
    """
    return json_bytes(obj).decode()


def json_bytes(obj: Any) -> bytes:
    """`json_text(obj)` as UTF-8, what the log stores (orjson writes bytes: no round trip through str)."""
    data = orjson.dumps(obj)
    if b"null" in data and _has_non_finite(obj):
        raise ValueError("log message holds NaN or infinity, which JSON cannot carry")
    return data


def _has_non_finite(obj: Any) -> bool:
    if isinstance(obj, float):
        return not math.isfinite(obj)
    if isinstance(obj, dict):
        return any(_has_non_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return any(_has_non_finite(v) for v in obj)
    return False


_PLAIN_TEXT = re.compile(r"[ -~]*")  # printable ASCII
_JSON_SPECIAL = re.compile(r'["\\]')


def _split(obj: Any, mark: str) -> tuple[str, ...]:
    """`json_text(obj)` cut around each place where it holds the string `mark`."""
    return tuple(json_text(obj).split(json_text(mark)))


def _entity_template(entity_id: str, **primitives: str) -> tuple[str, ...]:
    """An entity's text after `{"timestamp":<stamp>` (its first key), cut where the marked list goes."""
    text = _split(_entity(entity_id, {}, **{k: [v] for k, v in primitives.items()}), "@list@")
    return (text[0][len('{"timestamp":{}') :], *text[1:])


_OBJECTS_TEMPLATE = _entity_template(OBJECTS, cubes="@list@")
_LABELS_TEMPLATE = _entity_template(LABELS, texts="@list@")
_MOVE_TEMPLATE = _entity_template(MOVE, arrows="@list@")
_LABEL_TEMPLATE = _split(_label("@list@", "@list@"), "@list@")  # around the position and the text


@functools.cache
def _hundredths() -> tuple[np.ndarray, np.ndarray]:
    """(thresholds, texts): f"{p:.2f}" is texts[searchsorted(thresholds, p, "right")] for p in [0, 1].

    Threshold k is the smallest double that formats as k / 100 or more, found by
    bisection on the bit patterns of non-negative doubles (whose order is their
    values' order) against Python's own formatting, so the lookup agrees with it
    exactly; it turns a step's 3 n `format` calls into one vectorised search.
    """

    def hundredths(bits: int) -> int:
        return round(float(f"{np.int64(bits).view(np.float64):.2f}") * 100)

    thresholds = []
    low = 0
    for k in range(1, 101):
        high = int(np.float64(1.0).view(np.int64))
        while low < high:  # the smallest bit pattern whose value formats as >= k / 100
            mid = (low + high) // 2
            if hundredths(mid) >= k:
                high = mid
            else:
                low = mid + 1
        thresholds.append(low)
    texts = np.array([f"{k / 100:.2f}" for k in range(101)], dtype=object)
    return np.array(thresholds, dtype=np.int64).view(np.float64), texts


class SceneEncoder:
    """`scene_update` already serialised, from cached pieces and plain floats.

    The log stores JSON as compact `json_text(msg)`, which is compositional: a
    list's text is its items' texts joined by commas. So the objects entity is its
    fixed text around the joined cubes, and a cube's text is kept per object, pose
    and class: in a step one object moves and a few change class, so most cubes
    are dictionary look-ups. The bytes equal those of serialising `scene_update`'s
    message (tests compare them); a step costs a fraction of building and encoding it.
    """

    def __init__(self, text: bool = False) -> None:
        self.text = text
        self._header: EpisodeHeader | None = None
        self._ids: frozenset[str] = frozenset()  # what an update shows, without and with the arrow
        self._ids_with_move: frozenset[str] = frozenset()
        self._half: list[float] = []  # half of each object's height
        self._lift: list[float] = []  # from the centre to the label: half the height + TEXT_LIFT
        self._cubes: list[dict[tuple[bytes, int | None], str]] = []  # per object: (pose, class) -> cube
        self._tops: list[dict[bytes, str]] = []  # per object: pose -> label position
        self._probs_format = " ".join(f"{name[0]} {{:.2f}}" for name in keys.LABEL_NAMES)
        self._initials = tuple(f"{name[0]} " for name in keys.LABEL_NAMES)
        # Label texts are ASCII without quotes or backslashes, so quoting them is their JSON.
        assert all(_PLAIN_TEXT.fullmatch(n) and not _JSON_SPECIAL.search(n) for n in keys.LABEL_NAMES)

    def _start(self, header: EpisodeHeader) -> None:
        self._header = header
        n = header.n_objects
        self._cubes = [{} for _ in range(n)]
        self._tops = [{} for _ in range(n)]
        self._ids = frozenset([OBJECTS, LABELS] if self.text else [OBJECTS])
        self._ids_with_move = self._ids | {MOVE}
        heights = header.sizes[:, 2].tolist()
        self._half = [h / 2.0 for h in heights]
        self._lift = [h / 2.0 + TEXT_LIFT for h in heights]

    def _cube(self, i: int, pose: list[float], raw: bytes, code: int | None) -> str:
        """The text of object i's cube at `pose` in the colour of class `code` (as scene_update)."""
        x, y, z = pose
        size = self._header.sizes[i]
        center = np.array([x, y, z + self._half[i]])  # box_center's arithmetic
        text = self._cubes[i][raw, code] = json_text(_cube(center, size, class_color(code)))
        return text

    def _top(self, i: int, pose: list[float], raw: bytes) -> str:
        x, y, z = pose
        # centre + (0, 0, lift) as numpy adds it: x + 0.0, y + 0.0
        text = self._tops[i][raw] = json_text(_xyz(x + 0.0, y + 0.0, z + self._half[i] + self._lift[i]))
        return text

    def _texts(self, step: StepRecord, codes: list, labels: list) -> list[str]:
        """The JSON strings of `object_text` of every object, from plain lists."""
        names = keys.LABEL_NAMES
        heads = [f'"{i} {"?" if code is None else names[code]}' for i, code in enumerate(codes)]
        if step.probs is None:
            return [h + '"' for h in heads]
        probs = self._probability_texts(step.probs)
        if step.labels is None:
            return [f'{h} | {p}"' for h, p in zip(heads, probs, strict=True)]
        return [f'{h} | expert {names[lab]} | {p}"' for h, lab, p in zip(heads, labels, probs, strict=True)]

    def _probability_texts(self, probs: np.ndarray) -> list[str]:
        """Per object "t 0.12 l 0.80 i 0.08", as `object_text` writes them."""
        if np.signbit(probs).any() or not probs.max() <= 1.0:  # outside the table, -0.0 or NaN: format
            return [self._probs_format.format(*row) for row in probs.tolist()]
        thresholds, texts = _hundredths()
        rows = texts[np.searchsorted(thresholds, probs, side="right")].tolist()
        a, b, c = self._initials  # the paper's three classes; an f-string is 3x a str.format here
        return [f"{a}{x} {b}{y} {c}{z}" for x, y, z in rows]

    def encode(
        self, header: EpisodeHeader, step: StepRecord, time_ns: int, shown: AbstractSet[str]
    ) -> tuple[bytes, frozenset[str]]:
        """The serialised SceneUpdate of one step (as `scene_update`), and the ids it shows."""
        if header is not self._header:
            self._start(header)
        stamp = _stamp(time_ns)
        head = f'{{"timestamp":{{"sec":{stamp["sec"]},"nsec":{stamp["nsec"]}}}'  # = json_text(stamp)
        classes = step.classes
        n = header.n_objects
        codes = [None] * n if classes is None else classes.tolist()
        raw, width = step.poses.tobytes(), step.poses.itemsize * 3  # one row's bytes: the cache key
        rows = [raw[i * width : (i + 1) * width] for i in range(n)]
        known = self._cubes
        poses = None
        cubes = []
        for i, (row, code) in enumerate(zip(rows, codes, strict=True)):
            found = known[i].get((row, code))
            if found is None:
                poses = poses or step.poses.tolist()
                found = self._cube(i, poses[i], row, code)
            cubes.append(found)
        before, after = _OBJECTS_TEMPLATE
        out = [head, before, ",".join(cubes), after]
        if self.text:
            poses = poses or step.poses.tolist()
            tops = [self._tops[i].get(r) or self._top(i, poses[i], r) for i, r in enumerate(rows)]
            labels = [None] * n if step.labels is None else step.labels.tolist()
            a, b, c = _LABEL_TEMPLATE
            texts = self._texts(step, codes, labels)
            before, after = _LABELS_TEMPLATE
            joined = ",".join([f"{a}{top}{b}{text}{c}" for top, text in zip(tops, texts, strict=True)])
            out += [",", head, before, joined, after]
        ids = self._ids
        if step.move is not None:
            m = step.move
            half = self._half[m.node]
            x, y, z = step.poses[m.node].tolist()
            tail = (x, y, z + half)  # box_center, in plain floats
            x, y, z = m.dest.tolist()
            color = LABEL_COLORS[m.kind] if step.legal else ILLEGAL_COLOR
            before, after = _MOVE_TEMPLATE
            out += [",", head, before, json_text(_arrow(tail, (x, y, z + half), color)), after]
            ids = self._ids_with_move
        gone = shown - ids
        deletions = [{"timestamp": stamp, "type": 0, "id": name} for name in sorted(gone)]
        text = '{"deletions":' + (json_text(deletions) if gone else "[]") + ',"entities":['
        return (text + "".join(out) + "]}").encode(), ids


def _xyz(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}
