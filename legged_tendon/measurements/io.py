"""``read_log`` / ``write_log``: the file format is chosen by the suffix.

======================  ======  =====  =====================================================
suffix                  read    write  metadata
======================  ======  =====  =====================================================
``.npz``                yes     yes    ``__meta__`` entry (JSON)
``.csv``                yes     yes    sidecar ``<file>.meta.json``
``.h5`` / ``.hdf5``     yes     yes    root attribute ``meta`` (JSON)
``.parquet``            yes     yes    schema metadata ``legged_tendon_meta`` (JSON)
``.mcap``               yes     no     metadata record ``legged_tendon_meta`` or sidecar
======================  ======  =====  =====================================================
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from legged_tendon.measurements._files import atomic_write, check_input, sidecar_path
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import LogError, complete_meta
from legged_tendon.measurements.validate import validate_log

WRITE_SUFFIXES = (".npz", ".csv", ".h5", ".hdf5", ".parquet")
READ_SUFFIXES = WRITE_SUFFIXES + (".mcap",)


def _suffix(path: Path, allowed: tuple[str, ...], action: str) -> str:
    suffix = path.suffix.lower()
    if suffix not in allowed:
        raise LogError(f"{path}: cannot {action} {suffix or 'suffix-less'} files (supported: {', '.join(allowed)})")
    return suffix


def _stored_meta(log: Log) -> dict:
    """``complete_meta`` of the log, with every unit the log itself declares kept as declared (the file
    must say what the data are in, not what the schema wants them to be in)."""
    meta = complete_meta(log.meta, list(log.channels))
    given = log.meta.get("units")
    if isinstance(given, dict):
        for name, unit in given.items():
            if name in meta["units"] and unit is not None:
                meta["units"][name] = str(unit)
    return meta


def write_log(log: Log, path: str | Path, *, overwrite: bool = False, validate: bool = True) -> Path:
    """Write ``log`` to ``path`` in the format given by its suffix (.npz .csv .h5/.hdf5 .parquet).

    The metadata written is ``log.meta`` completed with schema_version, default conventions and the
    units of the channels present; a unit the log declares is never rewritten (with ``validate=False`` a
    log declaring ``units.q = "deg"`` is written as "deg", and reading it back with validation then fails
    naming the channel; with ``validate`` such a log is refused). The write is atomic (temporary file +
    rename); an existing file is only replaced with ``overwrite=True``. With ``validate`` (default) the
    log is checked first.

    Returns:
        The path written.
    """
    path = Path(path)
    suffix = _suffix(path, WRITE_SUFFIXES, "write")
    if not isinstance(log, Log):
        raise LogError(f"{path}: expected a Log, got {type(log).__name__}")
    src = str(path)
    if validate:
        validate_log(log, source=src)
    meta = _stored_meta(log)
    if suffix == ".npz":
        from legged_tendon.measurements.io_npz import write_npz

        atomic_write([path], lambda t: write_npz(log, t[0], meta), overwrite=overwrite)
    elif suffix == ".csv":
        from legged_tendon.measurements.io_csv import write_csv

        atomic_write([path, sidecar_path(path)], lambda t: write_csv(log, t[0], t[1], meta, src),
                     overwrite=overwrite)
    elif suffix in (".h5", ".hdf5"):
        from legged_tendon.measurements.io_hdf5 import write_hdf5

        atomic_write([path], lambda t: write_hdf5(log, t[0], meta), overwrite=overwrite)
    else:
        from legged_tendon.measurements.io_parquet import write_parquet

        atomic_write([path], lambda t: write_parquet(log, t[0], meta, src), overwrite=overwrite)
    return path


def read_log(path: str | Path, *, topic_map: Mapping[str, Any] | None = None, validate: bool = True,
             required: Iterable[str] | None = None) -> Log:
    """Read a log file (.npz .csv .h5/.hdf5 .parquet, or .mcap with a ``topic_map``).

    The file is opened read-only and never modified. Structural problems (truncated or corrupt file,
    missing metadata, malformed header) always raise :class:`LogError`; with ``validate`` (default) the
    log is also checked by :func:`validate_log` with ``required``.

    Args:
        path: the file.
        topic_map: MCAP only: channel -> {"topic", "field", optional "index", "scale", "stamp",
            "interp"}; see :mod:`legged_tendon.measurements.io_mcap`.
        validate: run :func:`validate_log` on the result.
        required: channels the caller needs besides ``time``.
    """
    path = Path(path)
    suffix = _suffix(path, READ_SUFFIXES, "read")
    if topic_map is not None and suffix != ".mcap":
        raise LogError(f"{path}: topic_map applies to .mcap files only")
    check_input(path)
    if suffix == ".npz":
        from legged_tendon.measurements.io_npz import read_npz

        log = read_npz(path)
    elif suffix == ".csv":
        from legged_tendon.measurements.io_csv import read_csv

        log = read_csv(path)
    elif suffix in (".h5", ".hdf5"):
        from legged_tendon.measurements.io_hdf5 import read_hdf5

        log = read_hdf5(path)
    elif suffix == ".parquet":
        from legged_tendon.measurements.io_parquet import read_parquet

        log = read_parquet(path)
    else:
        from legged_tendon.measurements.io_mcap import read_mcap

        if topic_map is None:
            raise LogError(f"{path}: reading MCAP needs a topic_map (channel -> topic/field)")
        log = read_mcap(path, topic_map)
    if validate:
        validate_log(log, required=required, source=str(path))
    return log
