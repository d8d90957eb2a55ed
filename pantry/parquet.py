"""Parquet bytes written with fixed options, so the same table always gives the same bytes.

Every table pantry writes goes through `parquet_bytes`; the caller then writes the
bytes atomically (pantry.atomic) and can hash them before they reach the disk.
"""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq


def parquet_bytes(
    table: pa.Table,
    sorting_columns: tuple[pq.SortingColumn, ...] | None = None,
    use_dictionary: bool | list[str] = True,
) -> bytes:
    """The Parquet file of `table`: zstd, statistics on, and the given sort order recorded."""
    sink = pa.BufferOutputStream()
    pq.write_table(
        table,
        sink,
        compression="zstd",
        write_statistics=True,
        use_dictionary=use_dictionary,
        sorting_columns=sorting_columns,
    )
    return sink.getvalue().to_pybytes()
