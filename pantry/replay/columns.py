"""Rows of a replay gathered per entity and sent to Rerun as columns, a few calls in all.

A replay of 100 episodes of 15 objects is some 60 000 rows. Logged one `rec.log` at a
time, each costs a Python-to-Rust crossing and, with a viewer's low-latency batching,
a small chunk of its own (schema and index every time): 70 CPU s and 70x the MCAP's
bytes. Gathered here and sent with `rr.send_columns` once per entity and component set
at the end, they cost a few dozen calls and land in large chunks.

Rerun resolves a component at a time by the latest row at or before it, and rows at
one time by the order they were sent: so the clears go first (an episode's clear and
its first step share a tick, and the step must win).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
import rerun as rr

from pantry import keys


@dataclass
class _Group:
    """Rows of one entity that carry the same archetype and the same fields."""

    archetype: type
    times: list[tuple[int, int, int]] = field(default_factory=list)  # (tick, episode, step)
    fields: dict[str, list] = field(default_factory=lambda: defaultdict(list))


class Rows:
    """Rows to send, by (entity path, archetype, field names), in the order first seen."""

    def __init__(self) -> None:
        self._groups: dict[tuple, _Group] = {}
        self.time = (0, 0, 0)

    def set_time(self, tick: int, episode: int, step: int) -> None:
        self.time = (tick, episode, step)

    def add(self, path: str, archetype: type, **fields: object) -> None:
        """One row of `archetype` with `fields` (one value each: a row's single instance)."""
        group = self._groups.setdefault((path, archetype, tuple(fields)), _Group(archetype))
        group.times.append(self.time)
        for name, value in fields.items():
            group.fields[name].append(value)

    def clear(self, path: str, recursive: bool) -> None:
        self.add(path, rr.Clear, is_recursive=recursive)

    def send(self, rec: rr.RecordingStream) -> int:
        """Send every row, the clears first; returns the number of rows."""
        ordered = sorted(self._groups.items(), key=lambda kv: kv[1].archetype is not rr.Clear)
        rows = 0
        for (path, archetype, _), group in ordered:
            ticks, episodes, steps = (np.array(c, dtype=np.int64) for c in zip(*group.times))
            indexes = [
                rr.TimeColumn(keys.TIMELINE_TICK, sequence=ticks),
                rr.TimeColumn(keys.TIMELINE_EPISODE, sequence=episodes),
                rr.TimeColumn(keys.TIMELINE_STEP, sequence=steps),
            ]
            rec.send_columns(path, indexes=indexes, columns=_columns(archetype, group.fields))
            rows += len(ticks)
        return rows


def _columns(archetype: type, fields: dict[str, list]):
    if archetype is rr.BarChart:
        values = bar_values(np.array(fields["values"], dtype=np.float32))
        columns = [rr.ComponentColumn(rr.BarChart.descriptor_values(), _Arrow(values))]
        if "color" in fields:
            colors = rr.components.ColorBatch(np.array(fields["color"], dtype=np.uint8))
            columns.append(rr.ComponentColumn(rr.BarChart.descriptor_color(), colors))
        return columns
    return archetype.columns(**{k: _array(v) for k, v in fields.items()})


def _array(values: list) -> object:
    return np.array(values) if values and isinstance(values[0], (np.ndarray, float, int)) else values


class _Arrow:
    """An Arrow array as the component batch `rr.ComponentColumn` takes."""

    def __init__(self, array: pa.Array) -> None:
        self.array = array

    def as_arrow_array(self) -> pa.Array:
        return self.array


def bar_values(values: np.ndarray) -> pa.Array:
    """(T, K) float32 as T rows of a bar chart's values (Rerun's TensorData, one 1-D tensor a
    row), built in Arrow at once: `rr.BarChart` takes one tensor per call (about 0.5 ms each)."""
    t, k = values.shape
    typ = rr.BarChart(values[0]).values.as_arrow_array().type  # Rerun's own type, read off one
    shape_t, names_t, buffer_t = (typ.field(i).type for i in range(3))
    shape = pa.ListArray.from_arrays(
        pa.array(np.arange(t + 1, dtype=np.int32)), pa.array(np.full(t, k, np.uint64)), type=shape_t
    )
    children = []
    for child in buffer_t:
        if child.name == "F32":
            offsets = pa.array(np.arange(0, t * k + 1, k, dtype=np.int32))
            children.append(pa.ListArray.from_arrays(offsets, pa.array(values.reshape(-1)), type=child.type))
        else:
            children.append(pa.array([], type=child.type))
    code = next(buffer_t.type_codes[i] for i, c in enumerate(buffer_t) if c.name == "F32")
    buffer = pa.UnionArray.from_dense(
        pa.array(np.full(t, code, np.int8)),
        pa.array(np.arange(t, dtype=np.int32)),
        children,
        [c.name for c in buffer_t],
        list(buffer_t.type_codes),
    )
    fields = list(typ)
    fields[2] = pa.field(fields[2].name, buffer.type, fields[2].nullable)  # from_dense drops "not null"
    return pa.StructArray.from_arrays([shape, pa.nulls(t, type=names_t), buffer], fields=fields)
