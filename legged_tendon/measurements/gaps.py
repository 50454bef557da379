"""Gaps in a log's time axis: dropped samples or a logger pause.

A time step longer than ``GAP_FACTOR`` sample periods (1 / rate_hz) is a gap. The replays run a log sample
after sample as if it were contiguous, so across a gap the chain's memory (a delay line, a filter, the
previous torque) and the offline velocity filter see a jump that did not happen; the workbench leaves the
samples around each gap out of its fits (``sysid.data.prepare``, ``ReplayConfig.gap_settle_s``) and the
Newton replay drops the predictions of a window after a gap inside it. Small jitter (steps up to 1.5
periods) is not a gap.
"""

from __future__ import annotations

import numpy as np

GAP_FACTOR = 1.5  # a time step longer than this many sample periods is a gap


def gap_starts(time: np.ndarray, rate_hz: float, factor: float = GAP_FACTOR) -> np.ndarray:
    """Indices i (1 <= i < T) of the first sample after each gap: time[i] - time[i-1] > factor / rate_hz (s, Hz)."""
    t = np.asarray(time, dtype=np.float64)
    if t.size < 2:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(np.diff(t) > factor / float(rate_hz)) + 1


def gaps_before(time: np.ndarray, rate_hz: float, factor: float = GAP_FACTOR) -> np.ndarray:
    """(T,) number of gaps at or before each sample: samples i and j > i are contiguous iff the counts agree."""
    count = np.zeros(np.size(time), dtype=np.int64)
    count[gap_starts(time, rate_hz, factor)] = 1
    return np.cumsum(count)


def describe_gaps(time: np.ndarray, starts: np.ndarray) -> str:
    """One phrase: how many gaps, the longest (s) and where it starts (s from the log's start)."""
    t = np.asarray(time, dtype=np.float64)
    lengths = t[starts] - t[starts - 1]
    k = int(np.argmax(lengths))
    return (f"{starts.size} gap(s) in time (longest {lengths[k]:.4g} s, after t = {t[starts[k] - 1] - t[0]:.4g} s)")
