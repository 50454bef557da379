"""Repeated samples: a logger that wrote the same sample twice (same time stamp, same values).

The schema needs a strictly increasing time axis (``validate_log``). A row that repeats the row before it
exactly, time and every channel, carries no information, so the workbench reads such a log with the
repeats left out (:func:`drop_repeated_samples`) and says how many. Two *different* samples at the same
time stay an error: which one is right is not for the workbench to guess. The input log is never modified.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.measurements.log import Log


def drop_repeated_samples(log: Log) -> tuple[Log, int]:
    """(log without the rows that repeat their predecessor exactly, number of rows left out).

    A log without repeats is returned as it is (same object). NaN values compare equal here (a repeated
    dropout is still a repeat)."""
    t = log.channels.get("time")
    if t is None or t.shape[0] < 2:
        return log, 0
    same = np.diff(t) == 0
    if not same.any():
        return log, 0
    for name, arr in log.channels.items():
        if name == "time" or arr.shape[0] != t.shape[0]:
            continue
        a, b = arr[1:], arr[:-1]
        equal = (a == b) | (np.isnan(a) & np.isnan(b))
        same &= equal.reshape(equal.shape[0], -1).all(axis=1)
    n = int(same.sum())
    if not n:
        return log, 0
    keep = np.r_[True, ~same]
    return Log({k: v[keep] if v.shape[0] == t.shape[0] else v for k, v in log.channels.items()}, dict(log.meta)), n
