"""HDF5 layout: one float64 dataset per channel at the file root (``time`` (T,), others (T, width)) and
the metadata JSON in the root attribute ``meta``. Files are opened read-only and without HDF5 file
locking for reading."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from legged_tendon.measurements._files import build_log
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import LogError, dumps_meta, loads_meta


def write_hdf5(log: Log, tmp: Path, meta: dict) -> None:
    """Write ``log`` (with the completed ``meta``) to ``tmp``."""
    with h5py.File(tmp, "w") as f:
        for name, arr in log.channels.items():
            f.create_dataset(name, data=np.ascontiguousarray(arr, dtype=np.float64))
        f.attrs["meta"] = dumps_meta(meta)


def read_hdf5(path: Path) -> Log:
    """Read an HDF5 log; LogError for unreadable files, groups, non-numeric datasets or missing meta."""
    try:
        f = h5py.File(path, "r", locking=False)
    except Exception as exc:  # noqa: BLE001 - OSError for truncated/non-HDF5 files
        raise LogError(f"{path}: cannot open HDF5 (truncated or corrupt?): {exc}") from None
    try:
        with f:
            if "meta" not in f.attrs:
                raise LogError(f"{path}: no root attribute 'meta' (not a legged_tendon log?)")
            raw = f.attrs["meta"]
            meta = loads_meta(raw if isinstance(raw, (str, bytes)) else str(raw), str(path))
            channels = {}
            for name, obj in f.items():
                if not isinstance(obj, h5py.Dataset):
                    raise LogError(f"{path}: {name!r} is a group; channels must be datasets at the root")
                if obj.dtype.kind not in "fiub":
                    raise LogError(f"{path}: channel {name!r} has non-numeric dtype {obj.dtype}")
                channels[name] = obj[()]
    except LogError:
        raise
    except Exception as exc:  # noqa: BLE001 - damaged chunks surface only when read
        raise LogError(f"{path}: cannot read HDF5 (truncated or corrupt?): {exc}") from None
    return build_log(channels, meta, path)
