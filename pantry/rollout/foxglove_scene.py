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
    top = center + np.array([0.0, 0.0, size[2] / 2.0 + TEXT_LIFT])
    label = None if step.labels is None else int(step.labels[i])
    meta = _object_metadata(header.object_types[i], code, label)
    return _object_layout(
        f"object/{i}",
        stamp,
        _vec(center),
        _vec(size),
        _rgba(class_color(code)),
        _vec(top),
        object_text(step, i, code),
        meta,
    )


def _object_metadata(object_type: str, code: int | None, label: int | None) -> list[dict[str, str]]:
    meta = [{"key": "type", "value": object_type}]
    if code is not None:
        meta.append({"key": "class", "value": keys.LABEL_NAMES[code]})
    if label is not None:
        meta.append({"key": "expert", "value": keys.LABEL_NAMES[label]})
    return meta


def _object_layout(
    entity_id: str, stamp: Any, center: Any, size: Any, color: Any, top: Any, text: Any, meta: Any
) -> dict[str, Any]:
    """An object's entity from its parts (also filled with placeholders: `SceneEncoder` templates)."""
    cube = {"pose": {"position": center, "orientation": dict(_IDENTITY)}, "size": size, "color": color}
    label = {
        "pose": {"position": top, "orientation": dict(_IDENTITY)},
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": _rgba(TEXT_COLOR),
        "text": text,
    }
    return _entity(entity_id, stamp, cubes=[cube], texts=[label], metadata=meta)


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


_SLOTS = ("center", "color", "top", "text", "meta")  # what varies in an object's entity text
_PLAIN_TEXT = re.compile(r"[ -~]*")  # printable ASCII
_JSON_SPECIAL = re.compile(r'["\\]')


def _template(entity: dict[str, Any], marks: dict[str, str]) -> tuple[list[str], list[str]]:
    """An entity's text after its timestamp, as literal pieces around the slots marked in it.

    `entity` holds the marker string `marks[slot]` where each slot's value goes.
    Returns (pieces, slots): the text is pieces[0] + value of slots[0] + pieces[1]
    + ... + pieces[-1].
    """
    text = json_text(entity)
    text = text[len('{"timestamp":') + len(json_text(entity["timestamp"])) :]
    quoted = {slot: json_text(mark) for slot, mark in marks.items()}
    pieces, slots = [text], []
    while True:
        found = [(pieces[-1].find(q), slot) for slot, q in quoted.items()]
        found = [(at, slot) for at, slot in found if at >= 0]
        if not found:
            return pieces, slots
        at, slot = min(found)
        rest = pieces.pop()
        pieces += [rest[:at], rest[at + len(quoted[slot]) :]]
        slots.append(slot)


def _fill(pieces: list[str], slots: list[str], values: dict[str, str]) -> tuple[list[str], list[str]]:
    """The template with the slots in `values` written into its pieces."""
    out, left = [pieces[0]], []
    for slot, piece in zip(slots, pieces[1:], strict=True):
        if slot in values:
            out[-1] += values[slot] + piece
        else:
            out.append(piece)
            left.append(slot)
    return out, left


# An object entity's template, built once from `_object_layout` (its one definition) with
# a marker string in each slot; each episode writes in the ids and sizes.
_OBJECT_SLOTS = ("id", "size", "center", "color", "top", "text", "meta")
_OBJECT_MARKS = {slot: f"@{slot}@" for slot in _OBJECT_SLOTS}
_OBJECT_TEMPLATE = _template(
    _object_layout(**{k if k != "id" else "entity_id": v for k, v in _OBJECT_MARKS.items()}, stamp={}),
    _OBJECT_MARKS,
)


_MOVE_TEMPLATE = _template(_entity("move", {}, arrows=["@arrow@"]), {"arrow": "@arrow@"})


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
    """`scene_update` already serialised, from a per-episode template and plain floats.

    The log stores JSON as compact `json_text(msg)`, which is compositional: a
    list's text is its items' texts joined by commas. Within an episode the text of
    a step's entity list is a fixed sequence of literal pieces (the table, the
    staging strip, the goals, every object entity's constant parts: see
    `_object_template`) around slots: each entity's timestamp, and per object its
    position (text kept per pose, so only a moved object is formatted again), its
    class colour, metadata (kept per class) and label text. A step fills the slots
    from plain lists and joins once. The bytes equal those of serialising
    `scene_update`'s message (tests compare them); a step costs a fraction of
    building and encoding the whole scene (benchmarks/rollout.py).
    """

    def __init__(self) -> None:
        self._header: EpisodeHeader | None = None
        self._pieces: list[str] = []  # the literal text between slots, len(slots) + 1 of them
        self._n_slots = 0
        self._object_slots: list[str] = []  # the slot order inside one object's entity
        self._ids: frozenset[str] = frozenset()  # what an update shows, without and with the arrow
        self._ids_with_move: frozenset[str] = frozenset()
        self._half: list[float] = []  # half of each object's height
        self._lift: list[float] = []  # from the centre to the label: half the height + TEXT_LIFT
        self._where: list[dict[bytes, tuple[str, str]]] = []  # per object: pose -> (centre, top) text
        self._meta: dict[tuple[int, int | None, int | None], str] = {}
        self._colors = {code: json_text(_rgba(class_color(code))) for code in (None, 0, 1, 2)}
        self._probs_format = " ".join(f"{name[0]} {{:.2f}}" for name in keys.LABEL_NAMES)
        self._initials = tuple(f"{name[0]} " for name in keys.LABEL_NAMES)
        # Label texts are ASCII without quotes or backslashes, so quoting them is their JSON.
        assert all(_PLAIN_TEXT.fullmatch(n) and not _JSON_SPECIAL.search(n) for n in keys.LABEL_NAMES)

    def _tail(self, entity: dict[str, Any]) -> str:
        """An entity's text after `{"timestamp":<stamp>` (its first key)."""
        text = json_text(entity)
        return text[len('{"timestamp":') + len(json_text(entity["timestamp"])) :]

    def _start(self, header: EpisodeHeader) -> None:
        self._header, self._meta = header, {}
        n = header.n_objects
        self._where = [{} for _ in range(n)]
        self._ids = frozenset(
            ["table", "staging", *(f"object/{i}" for i in range(n)), *(f"goal/{i}" for i in range(n))]
        )
        self._ids_with_move = self._ids | {"move"}
        stamp = {"sec": 0, "nsec": 0}
        # Slots, in order: stamp, stamp, then per object: stamp, its own slots, stamp (its goal).
        pieces = [""]
        for name, center, size, color in table_boxes(header.table):
            pieces += [self._tail(_entity(name, stamp, cubes=[_cube(center, size, color)])) + ","]
        for i in range(n):
            fixed = {"id": json_text(f"object/{i}"), "size": json_text(_vec(header.sizes[i]))}
            own, slots = _fill(*_OBJECT_TEMPLATE, fixed)
            self._object_slots = slots
            pieces += own[:-1] + [own[-1] + ","]
            goal = _cube(box_center(header.goals[i], header.sizes[i]), header.sizes[i], GOAL_COLOR)
            pieces += [self._tail(_entity(f"goal/{i}", stamp, cubes=[goal])) + ","]
        pieces[-1] = pieces[-1][:-1]  # no comma after the last entity
        self._pieces, self._n_slots = pieces, len(pieces) - 1
        heights = header.sizes[:, 2].tolist()
        self._half = [h / 2.0 for h in heights]
        self._lift = [h / 2.0 + TEXT_LIFT for h in heights]

    def _position(self, i: int, pose: list[float], raw: bytes) -> tuple[str, str]:
        """The centre and label-position texts of object i at `pose` (as box_center, top)."""
        found = self._where[i].get(raw)
        if not found:
            x, y, z = pose
            cz = z + self._half[i]
            # the label sits at centre + (0, 0, lift): x + 0.0 is what numpy's sum gives
            found = (json_text(_xyz(x, y, cz)), json_text(_xyz(x + 0.0, y + 0.0, cz + self._lift[i])))
            self._where[i][raw] = found
        return found

    def _metadata(self, i: int, code: int | None, label: int | None) -> str:
        key = (i, code, label)
        found = self._meta.get(key)
        if not found:
            found = self._meta[key] = json_text(_object_metadata(self._header.object_types[i], code, label))
        return found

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
        stamp = {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000}
        head = f'{{"timestamp":{{"sec":{stamp["sec"]},"nsec":{stamp["nsec"]}}}'  # = json_text(stamp)
        classes = step.classes
        n = header.n_objects
        codes = [None] * n if classes is None else classes.tolist()
        labels = [None] * n if step.labels is None else step.labels.tolist()
        raw, width = step.poses.tobytes(), step.poses.itemsize * 3  # one row's bytes: the cache key
        poses = step.poses.tolist()
        known = self._where
        rows = [raw[i * width : (i + 1) * width] for i in range(n)]
        where = [known[i].get(r) or self._position(i, poses[i], r) for i, r in enumerate(rows)]
        meta = self._meta
        values = {
            "center": [w[0] for w in where],
            "top": [w[1] for w in where],
            "color": [self._colors[c] for c in codes],
            "text": self._texts(step, codes, labels),
            "meta": [meta.get(k) or self._metadata(*k) for k in zip(range(n), codes, labels, strict=True)],
        }
        slots = [head] * self._n_slots
        stride = len(self._object_slots) + 2  # an object's stamp, its slots, its goal's stamp
        for k, slot in enumerate(self._object_slots):
            slots[3 + k :: stride] = values[slot]
        out = [""] * (2 * self._n_slots + 1)
        out[0::2], out[1::2] = self._pieces, slots
        ids = self._ids
        if step.move is not None:
            m = step.move
            half = self._half[m.node]
            x, y, z = poses[m.node]
            tail = (x, y, z + half)  # box_center, in plain floats
            x, y, z = m.dest.tolist()
            color = LABEL_COLORS[m.kind] if step.legal else ILLEGAL_COLOR
            (before, after), _ = _MOVE_TEMPLATE
            out += (",", head, before, json_text(_arrow(tail, (x, y, z + half), color)), after)
            ids = self._ids_with_move
        gone = shown - ids
        deletions = [{"timestamp": stamp, "type": 0, "id": name} for name in sorted(gone)]
        text = '{"deletions":' + (json_text(deletions) if gone else "[]") + ',"entities":['
        return (text + "".join(out) + "]}").encode(), ids


def _xyz(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}
