"""The 3D scene of a step as a `foxglove.SceneUpdate`, so a log opens in Foxglove's 3D panel.

The channel's schema is Foxglove's own JSON Schema of SceneUpdate (vendored from
foxglove-sdk in pantry/rollout/logs/schemas/); we send cubes and arrows, and every other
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
from pantry.rollout.records import EpisodeHeader, StepArrays, StepRecord, Table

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


def _xyz(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": x, "y": y, "z": z}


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
    return _arrow_message(
        [tx, ty, tz, *_x_to(direction).values(), length - head_length, head_length], _rgba(color)
    )


def _arrow_row(tx: float, ty: float, tz: float, hx: float, hy: float, hz: float) -> list[float]:
    """`_arrow`'s numbers from tail to head as plain floats, written out for `SceneEncoder`'s loop
    (the same float operations in the same order, so the same values bit for bit).

    Tail x, y, z, orientation x, y, z, w, shaft length, head length.
    """
    dx, dy, dz = hx - tx, hy - ty, hz - tz
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    head_length = min(0.03, 0.5 * length)
    if length > 0:
        x, y, z = dx / length, dy / length, dz / length
    else:
        x, y, z = 1.0, 0.0, 0.0
    if x < -1.0 + 1e-12:  # opposite to +x: `_x_to`'s half turn
        return [tx, ty, tz, 0.0, 0.0, 1.0, 0.0, length - head_length, head_length]
    w = 1.0 + x
    norm = math.sqrt(z * z + y * y + w * w)
    return [tx, ty, tz, 0.0 / norm, -z / norm, y / norm, w / norm, length - head_length, head_length]


def _arrow_message(numbers: Sequence[Any], color: Any) -> dict[str, Any]:
    """The arrow primitive of `_arrow`'s numbers (or of placeholders: `SceneEncoder`'s template)."""
    tx, ty, tz, qx, qy, qz, qw, shaft_length, head_length = numbers
    return {
        "pose": {
            "position": {"x": tx, "y": ty, "z": tz},
            "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
        },
        "shaft_length": shaft_length,
        "shaft_diameter": 0.006,
        "head_length": head_length,
        "head_diameter": 0.015,
        "color": color,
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
    """`json_text(obj)` as UTF-8, what the log stores (orjson writes bytes: no round trip through str).

    numpy arrays in `obj` are written as the nested lists `tolist()` would give, the
    same bytes (orjson formats float64 array items as it formats floats; tests check
    it), without building those lists.
    """
    data = orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)
    if b"null" in data and _has_non_finite(obj):
        raise ValueError("log message holds NaN or infinity, which JSON cannot carry")
    return data


def _has_non_finite(obj: Any) -> bool:
    if isinstance(obj, float):
        return not math.isfinite(obj)
    if isinstance(obj, np.ndarray):
        return obj.dtype.kind == "f" and not bool(np.isfinite(obj).all())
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


_ARROW_COLORS = [json_text(_rgba(c)) for c in LABEL_COLORS]  # by move kind; illegal: ILLEGAL_COLOR
_ILLEGAL_ARROW_COLOR = json_text(_rgba(ILLEGAL_COLOR))
_IDENTITY_TEXT = json_text(_IDENTITY)


# The texts of a vector, a cube and an arrow written out as f-strings: a template filled
# with `str.format` or `%` is parsed again on every call, and these run a few times per
# step. Each gives the bytes of `json_text` of the dict built the plain way (`_xyz`, `_cube`,
# `_arrow_message`); tests compare them.
def _vec_text(numbers: str) -> str:
    """The text of {"x", "y", "z"} from the text of its three numbers, "x,y,z"."""
    x, y, z = numbers.split(",")
    return f'{{"x":{x},"y":{y},"z":{z}}}'


def _cube_text(centre: str, size: str, color: str) -> str:
    """A cube's text from the text of its centre's three numbers, "x,y,z", and its size's and colour's texts."""
    x, y, z = centre.split(",")
    return (
        f'{{"pose":{{"position":{{"x":{x},"y":{y},"z":{z}}},"orientation":{_IDENTITY_TEXT}}},'
        f'"size":{size},"color":{color}}}'
    )


def _arrow_text(numbers: str, color: str) -> str:
    """An arrow's text from the text of its nine numbers (`_arrow_row`'s order) and its colour's text."""
    tx, ty, tz, qx, qy, qz, qw, shaft, head = numbers.split(",")
    return (
        f'{{"pose":{{"position":{{"x":{tx},"y":{ty},"z":{tz}}},'
        f'"orientation":{{"x":{qx},"y":{qy},"z":{qz},"w":{qw}}}}},'
        f'"shaft_length":{shaft},"shaft_diameter":0.006,"head_length":{head},"head_diameter":0.015,'
        f'"color":{color}}}'
    )


_ROW_BYTES = np.dtype((np.void, 24))  # three float64 as one item
_NO_CLASS = -1  # the code of an object with neither probabilities nor labels
_CLASS_COLORS = [json_text(_rgba(class_color(code))) for code in (0, 1, 2, None)]  # by code; [-1]: no class
_GOALS_TEMPLATE = _entity_template(GOALS, metadata="@list@", cubes="@list@")  # around the types, the cubes
_GOAL_COLOR = json_text(_rgba(GOAL_COLOR))


@functools.cache
def _table_entities(table: Table) -> tuple[str, ...]:
    """The table's and the staging strip's entities of `goals_update`, after their timestamp."""
    cut = len('{"timestamp":{}')
    return tuple(
        json_text(_entity(name, {}, cubes=[_cube(center, size, color)]))[cut:]
        for name, center, size, color in table_boxes(table)
    )


_NOT_SHOWN = -2  # a code no object has: every cube is built at an episode's first step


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
    and class. `encode_steps` takes the consecutive steps of an episode at once: in
    a step one object moves and a few change class, so numpy finds those cubes over
    all the steps in a few array operations and only theirs are looked up (or
    built); the arrows' numbers are computed for all steps together as well. The
    bytes equal those of serialising `scene_update`'s message (tests compare them);
    a step costs a fraction of building and encoding it.
    """

    def __init__(self, text: bool = False) -> None:
        self.text = text
        self._header: EpisodeHeader | None = None
        self._ids: frozenset[str] = frozenset()  # what an update shows, without and with the arrow
        self._ids_with_move: frozenset[str] = frozenset()
        self._half_array = np.empty(0)  # half of each object's height
        self._half: list[float] = []  # the same as Python floats, for the per-object label code
        self._lift: list[float] = []  # from the centre to the label: half the height + TEXT_LIFT
        self._sizes: list[str] = []  # per object: its size's text
        self._known_sizes: dict[bytes, str] = {}  # a size's 24 bytes -> its text
        self._tops: list[dict[bytes, str]] = []  # per object: pose -> label position
        self._shown_cubes: list[str] = []  # per object: its cube in the last step encoded
        self._shown_keys = np.empty((0, 4), dtype=np.int64)  # that step's poses bit for bit, and classes
        self._probs_format = " ".join(f"{name[0]} {{:.2f}}" for name in keys.LABEL_NAMES)
        self._initials = tuple(f"{name[0]} " for name in keys.LABEL_NAMES)
        # Label texts are ASCII without quotes or backslashes, so quoting them is their JSON.
        assert all(_PLAIN_TEXT.fullmatch(n) and not _JSON_SPECIAL.search(n) for n in keys.LABEL_NAMES)

    def _start(self, header: EpisodeHeader) -> None:
        self._header = header
        n = header.n_objects
        self._sizes = self._size_texts_of(header.sizes)
        self._half_array = header.sizes[:, 2] / 2.0
        self._tops = [{} for _ in range(n)]
        self._shown_cubes = [""] * n
        self._shown_keys = np.zeros((n, 4), dtype=np.int64)
        self._shown_keys[:, 3] = _NOT_SHOWN
        self._ids = frozenset([OBJECTS, LABELS] if self.text else [OBJECTS])
        self._ids_with_move = self._ids | {MOVE}
        self._half = self._half_array.tolist()
        self._lift = [h + TEXT_LIFT for h in self._half]

    def _size_texts_of(self, sizes: np.ndarray) -> list[str]:
        """Each object's size text; a catalog has a few sizes, so they are kept from episode to episode."""
        known = self._known_sizes
        if len(known) > 4096:  # sizes drawn at random: keep the memory bounded
            known.clear()
        rows = np.ascontiguousarray(sizes).view(_ROW_BYTES).ravel().tolist()  # (n,) 24 bytes each
        new = [i for i, row in enumerate(rows) if row not in known]
        if new:
            for i, text in zip(new, json_text(sizes[new])[2:-2].split("],["), strict=True):
                known[rows[i]] = _vec_text(text)
        return [known[row] for row in rows]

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
        (data,), ids = self.encode_steps(header, [step], [time_ns], shown)
        return data, ids

    def encode_steps(
        self,
        header: EpisodeHeader,
        steps: Sequence[StepRecord],
        times_ns: Sequence[int],
        shown: AbstractSet[str],
        arrays: StepArrays | None = None,
    ) -> tuple[list[bytes], frozenset[str]]:
        """The serialised SceneUpdates of consecutive steps of one episode (each as
        `scene_update` with the ids the one before showed), and the ids the last shows.

        `arrays`: the steps' arrays stacked (`StepArrays.of(steps)`), if the caller has them."""
        if header is not self._header:
            self._start(header)
        if not steps:
            return [], frozenset(shown)
        n, t_steps = header.n_objects, len(steps)
        arrays = arrays or StepArrays.of(steps)
        poses = arrays.poses
        keys = np.empty((t_steps + 1, n, 4), dtype=np.int64)  # per step and object: pose bits, class
        keys[0] = self._shown_keys
        keys[1:, :, :3] = poses.view(np.int64)
        keys[1:, :, 3] = codes = _classes(steps, arrays)  # (T, n)
        # Where a cube differs from the step before: its 4 booleans read as one int32 are not 0.
        at_step, objects = np.nonzero((keys[1:] != keys[:-1]).view(np.int32)[..., 0])  # (T, n) -> k, k
        new_cubes = self._cube_texts(poses[at_step, objects], objects, codes[at_step, objects])
        bounds = np.searchsorted(at_step, np.arange(t_steps + 1)).tolist()  # step t: bounds[t]:bounds[t + 1]
        objects = objects.tolist()
        arrows = iter(self._arrows(steps, arrays))
        cubes = self._shown_cubes
        objects_before, objects_after = _OBJECTS_TEMPLATE
        move_before, move_after = _MOVE_TEMPLATE
        labels_before, labels_after = _LABELS_TEMPLATE
        out_bytes = []
        for t, (step, time_ns) in enumerate(zip(steps, times_ns, strict=True)):
            for k in range(bounds[t], bounds[t + 1]):  # the cubes that differ from the step before
                cubes[objects[k]] = new_cubes[k]
            sec, nsec = divmod(time_ns, 1_000_000_000)
            head = f'{{"timestamp":{{"sec":{sec},"nsec":{nsec}}}'  # = json_text(_stamp(time_ns))
            ids = self._ids if step.move is None else self._ids_with_move
            deletions = "[]"
            if shown is not ids and (gone := shown - ids):
                deletions = json_text(
                    [{"timestamp": _stamp(time_ns), "type": 0, "id": name} for name in sorted(gone)]
                )
            labels = ""
            if self.text:
                step_codes = [None if c == _NO_CLASS else c for c in codes[t].tolist()]
                labels = f",{head}{labels_before}{self._labels(step, keys[t + 1, :, :3], step_codes)}{labels_after}"
            move = "" if step.move is None else f",{head}{move_before}{next(arrows)}{move_after}"
            out_bytes.append(
                f'{{"deletions":{deletions},"entities":[{head}{objects_before}{",".join(cubes)}{objects_after}'
                f"{labels}{move}]}}".encode()
            )
            shown = ids
        self._shown_keys = keys[-1].copy()
        return out_bytes, frozenset(shown)

    def encode_goals(self, header: EpisodeHeader, time_ns: int) -> bytes:
        """The serialised `goals_update` of an episode, from templates (its bytes; tests compare them)."""
        if header is not self._header:
            self._start(header)
        centres = header.goals.copy()
        centres[:, 2] += self._half_array  # box_center's arithmetic, as in `_cube_texts`
        rows = json_text(centres)[2:-2].split("],[")  # (n, 3) numbers
        cubes = ",".join(
            [_cube_text(row, size, _GOAL_COLOR) for row, size in zip(rows, self._sizes, strict=True)]
        )
        types = json_text([{"key": f"object/{i}", "value": t} for i, t in enumerate(header.object_types)])
        head = '{"timestamp":' + json_text(_stamp(time_ns))
        before, between, after = _GOALS_TEMPLATE
        entities = [head + body for body in _table_entities(header.table)]
        entities.append(f"{head}{before}{types[1:-1]}{between}{cubes}{after}")
        return ('{"deletions":[],"entities":[' + ",".join(entities) + "]}").encode()

    def _cube_texts(self, poses: np.ndarray, objects: np.ndarray, codes: np.ndarray) -> list[str]:
        """The cube texts of `objects` (k,) at `poses` (k, 3) in the colours of `codes` (k,) (as `_cube`)."""
        if not len(objects):
            return []
        centres = poses.copy()
        centres[:, 2] += self._half_array[objects]  # box_center's arithmetic; x and y untouched (-0.0 stays)
        rows = json_text(centres)[2:-2].split("],[")  # (k, 3) numbers
        sizes = self._sizes
        return [
            _cube_text(row, sizes[i], _CLASS_COLORS[code])
            for row, i, code in zip(rows, objects.tolist(), codes.tolist(), strict=True)
        ]

    def _arrows(self, steps: Sequence[StepRecord], arrays: StepArrays) -> list[str]:
        """The arrow texts of the steps that have a move, in step order (as `_arrow`)."""
        if not arrays.moving:
            return []
        moves = [steps[t].move for t in arrays.moving]
        nodes = [m.node for m in moves]
        tails = arrays.poses[arrays.moving, nodes]  # (m, 3), a copy: fancy indexing
        heads = arrays.dests.copy()
        tails[:, 2] += self._half_array[nodes]  # box_center: half the height above the pose
        heads[:, 2] += self._half_array[nodes]
        numbers = [
            _arrow_row(*tail, *head) for tail, head in zip(tails.tolist(), heads.tolist(), strict=True)
        ]
        rows = json_text(numbers)[2:-2].split("],[")  # (m, 9) floats
        return [
            _arrow_text(row, _ARROW_COLORS[m.kind] if steps[t].legal else _ILLEGAL_ARROW_COLOR)
            for row, t, m in zip(rows, arrays.moving, moves, strict=True)
        ]

    def _labels(self, step: StepRecord, bits: np.ndarray, codes: list) -> str:
        """The joined text primitives of the `labels` entity of one step."""
        n = len(codes)
        rows = [bits[i].tobytes() for i in range(n)]
        poses = None
        tops = []
        for i, r in enumerate(rows):
            top = self._tops[i].get(r)
            if top is None:
                poses = poses or step.poses.tolist()
                top = self._top(i, poses[i], r)
            tops.append(top)
        labels = [None] * n if step.labels is None else step.labels.tolist()
        a, b, c = _LABEL_TEMPLATE
        texts = self._texts(step, codes, labels)
        return ",".join([f"{a}{top}{b}{text}{c}" for top, text in zip(tops, texts, strict=True)])


def _classes(steps: Sequence[StepRecord], arrays: StepArrays) -> np.ndarray:
    """(T, n) `step.classes` of each step, with _NO_CLASS where there is none."""
    predicted = arrays.predicted
    codes = np.full(arrays.poses.shape[:2], _NO_CLASS, dtype=np.int64)
    if predicted:
        k = len(predicted)
        # The first k steps (all but an episode's final state, as a rule): a slice, cheaper than a list.
        codes[slice(0, k) if predicted[-1] == k - 1 else predicted] = arrays.probs.argmax(axis=2)
    for t, step in enumerate(steps):
        if step.probs is None and step.labels is not None:
            codes[t] = step.labels
    return codes
