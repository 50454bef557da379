"""Dropouts: samples where a sensor channel is NaN or inf (a lost packet, a sensor that did not answer).

A robot's logger writes NaN where a reading is missing. The schema does not allow NaN in a stored log
(``validate_log`` rejects it), but the workbench can still use such a log: :func:`fill_dropouts` returns a
copy in which every non-finite value of a per-sample channel is replaced by linear interpolation in time
between that column's finite neighbours (the nearest finite value at either end), and a mask of the rows
that held one. The replays run over the filled values (their memories need a contiguous input) and leave
those rows, and the samples around them, out of the fits (``sysid.data.prepare``; the Newton replay drops
its windows' predictions across them), so an interpolated value is never compared with a prediction.

The time axis itself is not filled: a NaN time stamp stays an error. A column with no finite value, or a
log whose dropout rows exceed ``max_share`` of its samples, is a ``LogError`` (too little is measured).
The input log is never modified.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import LogError, component_names

MAX_SHARE = 0.2  # at most this share of a log's rows may hold a NaN/inf


def fill_dropouts(log: Log, source: str = "", max_share: float = MAX_SHARE) -> tuple[Log, np.ndarray]:
    """(filled copy of ``log``, (T,) bool mask of the rows that held a NaN/inf in any channel).

    A log without dropouts is returned as it is (same object) with an all-False mask.

    Raises:
        LogError: a non-finite time stamp, a column without any finite value, or more than ``max_share``
            of the rows with a dropout (the message names the channel and column, or the share).
    """
    src = source or str(log.meta.get("source", "log"))
    t = log.channels.get("time")
    if t is None:
        return log, np.zeros(0, dtype=bool)
    T = t.shape[0]
    rows = np.zeros(T, dtype=bool)
    bad = {name: ~np.isfinite(arr) for name, arr in log.channels.items() if name != "time" and arr.shape[0] == T}
    bad = {name: b for name, b in bad.items() if b.any()}
    if not bad or not np.isfinite(t).all():  # a NaN time is for validate_log to name
        return log, rows
    names = log.meta.get("joint_names") or []
    channels = dict(log.channels)
    for name, b in bad.items():
        arr = log.channels[name].copy()
        for j in np.flatnonzero(b.any(axis=0)):
            good = ~b[:, j]
            if not good.any():
                comps = component_names(name, arr.shape[1], names)
                col = comps[j] if j < len(comps) else f"column {j}"
                raise LogError(f"{src}: channel {name!r} ({col}) has no finite sample (all NaN/inf)")
            arr[~good, j] = np.interp(t[~good], t[good], arr[good, j])
        channels[name] = arr
        rows |= b.any(axis=1)
    share = rows.mean()
    if share > max_share:
        raise LogError(f"{src}: {rows.sum()} of {T} samples ({100 * share:.0f} %) hold NaN/inf (at most "
                       f"{100 * max_share:.0f} % are filled and left out of a fit)")
    return Log(channels, dict(log.meta)), rows


def describe_dropouts(log: Log, rows: np.ndarray, source: str = "") -> str:
    """One phrase: how many rows held NaN/inf, in how many runs, the longest (s) and the channels."""
    src = source or str(log.meta.get("source", "log"))
    t = log.time
    idx = np.flatnonzero(rows)
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.r_[idx[0], idx[breaks + 1]]
    ends = np.r_[idx[breaks], idx[-1]]
    k = int(np.argmax(ends - starts))
    length = (ends[k] - starts[k] + 1) / float(log.rate_hz)
    chans = sorted(n for n, a in log.channels.items() if n != "time" and a.shape[0] == t.shape[0]
                   and not np.isfinite(a[idx]).all())
    return (f"{src}: {idx.size} sample(s) with NaN/inf in {', '.join(repr(c) for c in chans)} ({starts.size} run(s), "
            f"longest {length:.4g} s at t = {t[starts[k]] - t[0]:.4g} s)")
