"""What every dataset column means: dtype, unit, meaning and class codes, plus per-column stats.

One table of facts serves three readers: `info.json`'s `features`, the Parquet
fields' metadata (so a file copied out of its folder still explains itself) and
the dataset card. docs/data.md is the same contract in prose.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from pantry import keys

METRE = "m"


@dataclass(frozen=True)
class Feature:
    dtype: str  # Arrow's name for the type, e.g. "int32", "float64", "string"
    meaning: str
    unit: str | None = None  # None: a count, an index or a code, not a physical quantity
    classes: dict[int, str] | None = None  # code -> name, for categorical columns

    def as_json(self) -> dict:
        out: dict = {"dtype": self.dtype, "shape": [1], "unit": self.unit, "meaning": self.meaning}
        if self.classes is not None:
            out["classes"] = {str(code): name for code, name in self.classes.items()}
        return out


_AXES = ("x", "y", "z")
_LABEL_CLASSES = dict(enumerate(keys.LABEL_NAMES))

_ID_FEATURES = {
    keys.GRAPH_ID: Feature("int32", "the state this row belongs to: 0 .. n_graphs-1, one per graph"),
    keys.EPISODE_ID: Feature(
        "int32", "the expert episode the state comes from, numbered in generation order"
    ),
    keys.STEP: Feature("int16", "the state's index in its episode: 0 is the start configuration"),
}


def _xyz(names: tuple[str, ...], when: str) -> dict[str, Feature]:
    where = {
        "x": f"x of the centre of the box's footprint {when}",
        "y": f"y of the centre of the box's footprint {when}",
        "z": f"height of the box's bottom face {when} (0 = on the table)",
    }
    return {name: Feature("float64", where[axis], METRE) for name, axis in zip(names, _AXES)}


NODE_FEATURES: dict[str, Feature] = {
    **_ID_FEATURES,
    keys.NODE: Feature("int16", "the object's index in its scene: 0 .. n_objects-1, fixed over an episode"),
    keys.OBJECT_TYPE: Feature("string", "the catalog entry the box approximates (YCB name by default)"),
    **{
        name: Feature("float64", f"the box's extent along {axis}", METRE)
        for name, axis in zip(keys.SIZE, _AXES)
    },
    **_xyz(keys.POS, "in this state"),
    **_xyz(keys.GOAL, "at its goal"),
    keys.LABEL: Feature("int8", "the expert's label for the object in this state", classes=_LABEL_CLASSES),
}

GRAPH_FEATURES: dict[str, Feature] = {
    **_ID_FEATURES,
    keys.N_OBJECTS: Feature("int16", "objects in the scene: the graph's node count"),
    keys.ACTION_NODE: Feature("int16", "the object the expert moves from this state (a `node` value)"),
    keys.ACTION_KIND: Feature(
        "int8", "where the expert's move takes it", classes=dict(sorted(keys.ACTION_KIND_NAMES.items()))
    ),
    **_xyz(keys.DEST, "where the expert puts the moved object"),
}


def field_metadata(feature: Feature) -> dict[bytes, bytes]:
    """The Parquet field metadata of one column: unit, meaning and class names."""
    meta = {keys.FIELD_MEANING: feature.meaning.encode()}
    if feature.unit is not None:
        meta[keys.FIELD_UNIT] = feature.unit.encode()
    if feature.classes is not None:
        meta[keys.FIELD_CLASSES] = json.dumps(feature.as_json()["classes"]).encode()
    return meta


def features_json() -> dict:
    """info.json's `features`: {table: {column: {dtype, shape, unit, meaning[, classes]}}}."""
    return {
        keys.CONFIG_NODES: {name: f.as_json() for name, f in NODE_FEATURES.items()},
        keys.CONFIG_GRAPHS: {name: f.as_json() for name, f in GRAPH_FEATURES.items()},
    }


def column_stats(table: pa.Table, features: dict[str, Feature]) -> dict[str, dict]:
    """Per-column min/max/mean/std (population std) of a table, as LeRobot's `stats`.

    Categorical columns also get `counts` indexed by code (so 0, 1, 2 read in the
    paper's order, not alphabetically); `object_type` gets counts per name.
    """
    stats: dict[str, dict] = {}
    for name, feature in features.items():
        column = table.column(name)
        if feature.dtype == "string":
            names, counts = np.unique(np.asarray(column.to_pylist(), dtype=object), return_counts=True)
            stats[name] = {"count": len(column), "counts": {str(n): int(c) for n, c in zip(names, counts)}}
            continue
        values = column.to_numpy()
        if len(values) == 0:
            stats[name] = {"count": 0}
            continue
        as_float = values.astype(np.float64)
        entry: dict = {
            "count": int(len(values)),
            "min": _number(values.min()),
            "max": _number(values.max()),
            "mean": float(as_float.mean()),
            "std": float(as_float.std()),
        }
        if feature.classes is not None:
            entry["counts"] = [int(c) for c in np.bincount(values, minlength=max(feature.classes) + 1)]
        stats[name] = entry
    return stats


def _number(value: np.generic) -> int | float:
    return int(value) if np.issubdtype(value.dtype, np.integer) else float(value)
