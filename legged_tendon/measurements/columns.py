"""The flat column layout shared by CSV and Parquet: one column per scalar.

``time`` is the column ``"time"``; every other channel has one column per component,
``"<channel>.<component>"``: joint names for per-joint channels (``"q.left_knee_pitch"``), the spec's
components for fixed widths (``"base_pos.x"``, ``"base_quat.w"``, ``"contact.left"``) and ``0..k-1``
for user extras (a single-column extra is just ``"x_name"``).
"""

from __future__ import annotations

import numpy as np

from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import CHANNELS, LogError, component_names


def channel_columns(name: str, width: int, joint_names: list[str], src: str) -> list[str]:
    """Column names of one channel of the given width."""
    if name == "time":
        return ["time"]
    if name not in CHANNELS and width == 1:
        return [name]
    comps = component_names(name, width, joint_names)
    if len(comps) != width:
        raise LogError(f"{src}: channel {name!r} has width {width} but {len(comps)} components "
                       f"({', '.join(comps)}); cannot name its columns")
    return [f"{name}.{c}" for c in comps]


def flatten(log: Log, src: str) -> tuple[list[str], list[np.ndarray]]:
    """Column names and (T,) float64 columns of a log, ``time`` first."""
    joint_names = list(log.meta.get("joint_names") or [])
    names: list[str] = []
    cols: list[np.ndarray] = []
    for name in sorted(log.channels, key=lambda n: n != "time"):
        arr = log.channels[name]
        if name == "time":
            names.append("time")
            cols.append(arr)
            continue
        names.extend(channel_columns(name, arr.shape[1], joint_names, src))
        cols.extend(arr[:, j] for j in range(arr.shape[1]))
    return names, cols


def unflatten(names: list[str], cols: list[np.ndarray], joint_names: list[str], src: str) -> dict[str, np.ndarray]:
    """Channels from flat columns (inverse of :func:`flatten`); LogError for malformed headers.

    Columns of a schema channel may come in any order; they are put into the schema's component
    order. Columns of other channels keep their order.
    """
    seen: set[str] = set()
    groups: dict[str, list[tuple[str | None, np.ndarray]]] = {}
    for col_name, col in zip(names, cols):
        if not col_name:
            raise LogError(f"{src}: empty column name in header")
        if col_name in seen:
            raise LogError(f"{src}: duplicated column {col_name!r}")
        seen.add(col_name)
        ch, _, comp = col_name.partition(".")
        groups.setdefault(ch, []).append((comp if comp else None, col))
    out: dict[str, np.ndarray] = {}
    for ch, items in groups.items():
        comps = [c for c, _ in items]
        if ch == "time":
            if comps != [None]:
                raise LogError(f"{src}: time must be one column named 'time', got "
                               f"{', '.join('time' if c is None else 'time.' + c for c in comps)}")
            out["time"] = np.asarray(items[0][1], dtype=np.float64)
            continue
        spec = CHANNELS.get(ch)
        if spec is None:
            if None in comps and len(comps) > 1:
                raise LogError(f"{src}: channel {ch!r} mixes a plain column with '{ch}.<component>' columns")
            out[ch] = np.stack([np.asarray(c, dtype=np.float64) for _, c in items], axis=1)
            continue
        expected = component_names(ch, len(items), joint_names)
        if None in comps:
            raise LogError(f"{src}: column {ch!r} needs a component suffix, e.g. '{ch}.{expected[0]}'")
        missing = [c for c in expected if c not in comps]
        unknown = [c for c in comps if c not in expected]
        if unknown:
            raise LogError(f"{src}: unknown column '{ch}.{unknown[0]}' (components of {ch!r}: "
                           f"{', '.join(expected)})")
        if missing:
            raise LogError(f"{src}: channel {ch!r} is missing column(s) "
                           f"{', '.join(ch + '.' + c for c in missing)}")
        by_comp = dict(items)
        out[ch] = np.stack([np.asarray(by_comp[c], dtype=np.float64) for c in expected], axis=1)
    return out
