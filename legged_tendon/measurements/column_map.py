"""A robot's own CSV, read through a column map: no renaming, no sidecar.

A lab's logger (or a PlotJuggler / spreadsheet export) writes its own column names, units and extra
columns. A column map (TOML or JSON) says where each schema channel is, and carries the metadata:

```toml
robot = "tendon_biped"
joint_names = ["left_hip_pitch", "left_hip_roll", ...]   # the order of every channel's columns
rate_hz = 500                     # optional: 1 / median time step if left out
time = { column = "stamp_ms", scale = 0.001 }            # or time = "t" (seconds)

[channels]
q = "/joint_states/{joint}/position"                     # a pattern: {joint} runs over joint_names
qd = { columns = "/joint_states/{joint}/velocity" }
tau_j = { columns = ["tq0", "tq1", ...], scale = 0.001 } # a list in joint_names order; mN*m in the file
m_pos = { columns = "enc_{joint}", scale = 0.0015339807878856412 }  # counts -> rad (2 pi / 4096)
contact = ["foot_l", "foot_r"]

[meta]                            # optional: copied into the log's metadata (conventions, sensor_pipeline ...)
conventions = { tendon_stretch = "stretch" }
```

Each channel is a pattern string, a list of column names, or a table with ``columns`` (pattern or list)
and optional ``scale`` (one number, or one per column) and ``offset`` (same; added after scaling). The
data must be in SI units after ``scale`` and ``offset``. Columns the map does not name are not read (the
map says what the file holds). A column the map names that the file lacks is a one-line error naming it
and the file's closest names. A ``{joint}`` pattern is only for per-joint channels.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from legged_tendon.measurements._files import read_map_file
from legged_tendon.measurements.io_csv import read_csv_table
from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import CHANNELS, LogError, is_extra

TOP_KEYS = {"robot", "joint_names", "rate_hz", "time", "channels", "meta"}
ENTRY_KEYS = {"columns", "scale", "offset"}


@dataclass(frozen=True)
class ColumnMap:
    """A parsed column map (see the module doc).

    Attributes:
        robot: robot name for the log's metadata.
        joint_names: the order of every per-joint channel's columns.
        rate_hz: sample rate, Hz (None: from the time column).
        time: (column, scale, offset) of the time base (s after scaling).
        channels: channel -> (columns, scale per column, offset per column).
        meta: further metadata copied into the log.
    """

    robot: str
    joint_names: list[str]
    rate_hz: float | None
    time: tuple[str, float, float]
    channels: dict[str, tuple[list[str], np.ndarray, np.ndarray]] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


def _numbers(value: Any, n: int, what: str, src: str, default: float) -> np.ndarray:
    if value is None:
        return np.full(n, default)
    vals = [value] * n if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    if not isinstance(vals, list) or len(vals) != n or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in vals):
        raise LogError(f"{src}: {what} must be a finite number or a list of {n} numbers, got {value!r}")
    return np.asarray(vals, dtype=np.float64)


def _columns(spec: Any, channel: str, names: list[str], src: str) -> list[str]:
    per_joint = CHANNELS.get(channel) is not None and CHANNELS[channel].width == "D"
    if isinstance(spec, str):
        if "{joint}" not in spec:
            return [spec]
        if not per_joint:
            raise LogError(f"{src}: channels.{channel}: a {{joint}} pattern is for per-joint channels only")
        return [spec.replace("{joint}", j) for j in names]
    if isinstance(spec, list) and spec and all(isinstance(c, str) for c in spec):
        return list(spec)
    raise LogError(f"{src}: channels.{channel}: columns must be a column name, a '{{joint}}' pattern or a list of "
                   f"column names, got {spec!r}")


def load_column_map(path: str | Path) -> ColumnMap:
    """Parse a column map file (.toml, else JSON); LogError (one line, naming the key) for a bad one."""
    src = str(path)
    doc = read_map_file(path, "column map")
    unknown = sorted(set(doc) - TOP_KEYS)
    if unknown:
        raise LogError(f"{src}: unknown key(s) {unknown} (known: {', '.join(sorted(TOP_KEYS))})")
    for key in ("robot", "joint_names", "time", "channels"):
        if key not in doc:
            raise LogError(f"{src}: missing {key!r} (a column map needs robot, joint_names, time, channels)")
    robot, names = doc["robot"], doc["joint_names"]
    if not isinstance(robot, str) or not robot:
        raise LogError(f"{src}: robot must be a non-empty string, got {robot!r}")
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names) or len(
            set(names)) < len(names):
        raise LogError(f"{src}: joint_names must be a list of distinct joint names, got {names!r}")
    rate = doc.get("rate_hz")
    if rate is not None and not (isinstance(rate, (int, float)) and not isinstance(rate, bool) and rate > 0
                                 and np.isfinite(rate)):
        raise LogError(f"{src}: rate_hz must be a positive number (Hz), got {rate!r}")
    t = doc["time"]
    t = {"columns": t} if isinstance(t, str) else t
    if not isinstance(t, dict) or not isinstance(t.get("column", t.get("columns")), str):
        raise LogError(f"{src}: time must be a column name or a table {{column = ..., scale = ...}}, got {doc['time']!r}")
    bad = sorted(set(t) - {"column", "columns", "scale", "offset"})
    if bad:
        raise LogError(f"{src}: time: unknown key(s) {bad} (known: column, scale, offset)")
    tcol = t.get("column", t.get("columns"))
    tscale = float(_numbers(t.get("scale"), 1, "time.scale", src, 1.0)[0])
    toff = float(_numbers(t.get("offset"), 1, "time.offset", src, 0.0)[0])
    chans_doc = doc["channels"]
    if not isinstance(chans_doc, dict) or not chans_doc:
        raise LogError(f"{src}: channels must be a table of channel = columns")
    channels: dict[str, tuple[list[str], np.ndarray, np.ndarray]] = {}
    for name, entry in chans_doc.items():
        if name == "time":
            raise LogError(f"{src}: channels.time: the time base is the top-level 'time' key")
        if name not in CHANNELS and not is_extra(name):
            close = difflib.get_close_matches(name, list(CHANNELS), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else " (user extras must start with 'x_')"
            raise LogError(f"{src}: channels.{name}: not a schema channel{hint}")
        entry = entry if isinstance(entry, dict) else {"columns": entry}
        bad = sorted(set(entry) - ENTRY_KEYS)
        if bad:
            raise LogError(f"{src}: channels.{name}: unknown key(s) {bad} (known: columns, scale, offset)")
        if "columns" not in entry:
            raise LogError(f"{src}: channels.{name}: missing 'columns'")
        cols = _columns(entry["columns"], name, names, src)
        spec = CHANNELS.get(name)
        want = len(names) if spec is not None and spec.width == "D" else (
            spec.width if spec is not None and isinstance(spec.width, int) else None)
        if want is not None and len(cols) != want:
            raise LogError(f"{src}: channels.{name}: {len(cols)} column(s), the channel has {want}")
        channels[name] = (cols, _numbers(entry.get("scale"), len(cols), f"channels.{name}.scale", src, 1.0),
                          _numbers(entry.get("offset"), len(cols), f"channels.{name}.offset", src, 0.0))
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise LogError(f"{src}: meta must be a table")
    return ColumnMap(robot, list(names), None if rate is None else float(rate), (tcol, tscale, toff), channels,
                     dict(meta))


def read_mapped_csv(path: str | Path, cmap: ColumnMap | str | Path) -> Log:
    """Read a CSV through a column map (a :class:`ColumnMap` or its file); not validated (``validate_log``
    does that). LogError (one line) for a column the map names that the file lacks."""
    p = Path(path)
    cm = cmap if isinstance(cmap, ColumnMap) else load_column_map(cmap)
    header, data = read_csv_table(p)
    index: dict[str, int] = {}
    for k, name in enumerate(header):
        index.setdefault(name.strip(), k)

    def take(col: str, what: str) -> np.ndarray:
        if col not in index:
            close = difflib.get_close_matches(col, list(index), n=3)
            hint = f"; closest: {', '.join(repr(c) for c in close)}" if close else ""
            raise LogError(f"{p}: no column {col!r} ({what} in the column map){hint}")
        return data[:, index[col]]

    tcol, tscale, toff = cm.time
    time = take(tcol, "time") * tscale + toff
    chans: dict[str, np.ndarray] = {"time": time}
    for name, (cols, scale, offset) in cm.channels.items():
        arr = np.stack([take(c, f"{name} column {k}") for k, c in enumerate(cols)], axis=1)
        chans[name] = arr * scale[None, :] + offset[None, :]
    rate = cm.rate_hz
    if rate is None:
        steps = np.diff(time[np.isfinite(time)])
        steps = steps[steps > 0]
        if not steps.size:
            raise LogError(f"{p}: cannot tell the sample rate from column {tcol!r}: give rate_hz in the column map")
        rate = float(1.0 / np.median(steps))
    meta = {**cm.meta, "robot": cm.robot, "rate_hz": rate, "joint_names": list(cm.joint_names),
            "source": str(cm.meta.get("source", "hardware"))}
    return Log(chans, meta)
