"""NPZ layout: one array per channel (``time`` (T,), others (T, width), float64) plus ``__meta__``, a
0-d string array holding the metadata JSON. Uncompressed, loadable without pickle."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from legged_tendon.measurements._files import build_log
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import LogError, dumps_meta, loads_meta

META_ENTRY = "__meta__"


def write_npz(log: Log, tmp: Path, meta: dict) -> None:
    """Write ``log`` (with the completed ``meta``) to ``tmp``."""
    arrays = {name: np.ascontiguousarray(arr, dtype=np.float64) for name, arr in log.channels.items()}
    arrays[META_ENTRY] = np.array(dumps_meta(meta))
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)


def read_npz(path: Path) -> Log:
    """Read an NPZ log; LogError for files that are not a readable zip of arrays."""
    try:
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            if META_ENTRY not in names:
                raise LogError(f"{path}: no {META_ENTRY!r} entry (not a legged_tendon log?)")
            meta_arr = z[META_ENTRY]
            if meta_arr.dtype.kind != "U" or meta_arr.ndim != 0:
                raise LogError(f"{path}: {META_ENTRY!r} must be a 0-d string array")
            meta = loads_meta(str(meta_arr), str(path))
            channels = {}
            for name in names:
                if name == META_ENTRY:
                    continue
                arr = z[name]
                if arr.dtype.kind not in "fiub":
                    raise LogError(f"{path}: channel {name!r} has non-numeric dtype {arr.dtype}")
                channels[name] = arr
    except LogError:
        raise
    except Exception as exc:  # noqa: BLE001 - BadZipFile, EOFError, OSError, zlib/struct errors of a damaged archive
        raise LogError(f"{path}: cannot read NPZ (truncated or corrupt?): {type(exc).__name__}: {exc}") from None
    return build_log(channels, meta, path)
