"""Parquet layout: the flat columns of :mod:`columns` (float64, one per scalar, ``time`` first) and
the metadata JSON in the schema metadata under the key ``b"legged_tendon_meta"``.

Reading: float, integer and boolean columns are read as float64; a null cell is NaN, as an empty CSV cell
(a missing reading: ``measurements.dropouts`` fills it for the replay, ``validate_log`` refuses it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from legged_tendon.measurements._files import build_log
from legged_tendon.measurements.columns import flatten, unflatten
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import META_KEY, LogError, dumps_meta, loads_meta
from legged_tendon.measurements.validate import require_joint_names

META_KEY_BYTES = META_KEY.encode()


def write_parquet(log: Log, tmp: Path, meta: dict, src: str) -> None:
    """Write ``log`` (with the completed ``meta``) to ``tmp``."""
    names, cols = flatten(log, src)
    table = pa.table({n: pa.array(np.ascontiguousarray(c, dtype=np.float64)) for n, c in zip(names, cols)})
    table = table.replace_schema_metadata({META_KEY_BYTES: dumps_meta(meta).encode()})
    pq.write_table(table, tmp)


def _as_float64(col: pa.ChunkedArray) -> np.ndarray:
    """A numeric (or all-null) column as float64; a null is NaN (integers and booleans too: 0/1, NaN where null)."""
    if not col.null_count:
        return col.to_numpy().astype(np.float64, copy=False)
    return col.cast(pa.float64(), safe=False).fill_null(float("nan")).to_numpy().astype(np.float64, copy=False)


def read_parquet(path: Path) -> Log:
    """Read a Parquet log; LogError for unreadable files, missing metadata or non-numeric columns (a null
    reads as NaN, a missing reading, like an empty CSV cell)."""
    try:
        table = pq.read_table(path, memory_map=False)
    except Exception as exc:  # noqa: BLE001 - ArrowInvalid for truncated/non-Parquet files
        raise LogError(f"{path}: cannot read Parquet (truncated or corrupt?): {exc}") from None
    md = table.schema.metadata or {}
    if META_KEY_BYTES not in md:
        raise LogError(f"{path}: no schema metadata {META_KEY!r} (not a legged_tendon log?)")
    meta = loads_meta(md[META_KEY_BYTES], str(path))
    joint_names = require_joint_names(meta, str(path))
    cols = []
    for name, col in zip(table.column_names, table.columns):
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type) or pa.types.is_boolean(col.type)
                or pa.types.is_null(col.type)):  # a column of nulls only: all NaN
            raise LogError(f"{path}: column {name!r} has non-numeric type {col.type}")
        cols.append(_as_float64(col))
    return build_log(unflatten(list(table.column_names), cols, joint_names, str(path)), meta, path)
