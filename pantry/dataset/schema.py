"""The Parquet contract of DESIGN.md section 4: column names and types, once.

Every field is non-null (no row ever lacks a value) and carries its unit, meaning
and class names as field metadata (pantry.dataset.features).
"""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq

from pantry import keys
from pantry.dataset.features import GRAPH_FEATURES, NODE_FEATURES, Feature, field_metadata


def _schema(features: dict[str, Feature]) -> pa.Schema:
    return pa.schema(
        [
            pa.field(name, pa.type_for_alias(f.dtype), nullable=False, metadata=field_metadata(f))
            for name, f in features.items()
        ]
    )


NODES_SCHEMA = _schema(NODE_FEATURES)
GRAPHS_SCHEMA = _schema(GRAPH_FEATURES)

# Rows are written in this order; Parquet records it so engines can skip a sort.
NODES_SORTING = pq.SortingColumn.from_ordering(
    NODES_SCHEMA, [(keys.GRAPH_ID, "ascending"), (keys.NODE, "ascending")]
)
GRAPHS_SORTING = pq.SortingColumn.from_ordering(GRAPHS_SCHEMA, [(keys.GRAPH_ID, "ascending")])


def with_version(schema: pa.Schema) -> pa.Schema:
    """The schema with pantry's schema version in its key-value metadata."""
    return schema.with_metadata({keys.SCHEMA_VERSION_KEY: str(keys.SCHEMA_VERSION).encode()})
