"""The Parquet contract of DESIGN.md section 4: column names and types, once."""

from __future__ import annotations

import pyarrow as pa

from pantry import keys

NODES_SCHEMA = pa.schema(
    [
        (keys.GRAPH_ID, pa.int32()),
        (keys.EPISODE_ID, pa.int32()),
        (keys.STEP, pa.int16()),
        (keys.NODE, pa.int16()),
        (keys.OBJECT_TYPE, pa.string()),
        *[(name, pa.float64()) for name in keys.SIZE],
        *[(name, pa.float64()) for name in keys.POS],
        *[(name, pa.float64()) for name in keys.GOAL],
        (keys.LABEL, pa.int8()),
    ]
)

GRAPHS_SCHEMA = pa.schema(
    [
        (keys.GRAPH_ID, pa.int32()),
        (keys.EPISODE_ID, pa.int32()),
        (keys.STEP, pa.int16()),
        (keys.N_OBJECTS, pa.int16()),
        (keys.ACTION_NODE, pa.int16()),
        (keys.ACTION_KIND, pa.int8()),
        *[(name, pa.float64()) for name in keys.DEST],
    ]
)


def with_version(schema: pa.Schema) -> pa.Schema:
    """The schema with pantry's schema version in its key-value metadata."""
    return schema.with_metadata({keys.SCHEMA_VERSION_KEY: str(keys.SCHEMA_VERSION).encode()})
