"""Parquet layout: the flat columns of :mod:`columns` (float64, one per scalar, ``time`` first) and
the metadata JSON in the schema metadata under the key ``b"legged_tendon_meta"``."""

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


def read_parquet(path: Path) -> Log:
    """Read a Parquet log; LogError for unreadable files, missing metadata, nulls or non-numeric columns."""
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
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type) or pa.types.is_boolean(col.type)):
            raise LogError(f"{path}: column {name!r} has non-numeric type {col.type}")
        if col.null_count:
            first = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
            raise LogError(f"{path}: column {name!r} row {first} is null (missing value)")
        cols.append(col.to_numpy().astype(np.float64, copy=False))
    return build_log(unflatten(list(table.column_names), cols, joint_names, str(path)), meta, path)
