"""Gaps in a log's time axis: dropped samples or a logger pause.

A gap is a time step longer than ``GAP_FACTOR`` sample periods (P = 1 / rate_hz) after which the clock
*stays* shifted. Stamp jitter is not a gap: a late stamp makes a long step (1.6 P) and then a short one
(0.4 P), but no sample is missing and the clock is back on its grid. The clock is the residual
r_i = t_i - t_0 - i * P_m (s), P_m the median time step (the measured period, kept within ``RATE_TOL`` of
P, so a rate_hz slightly off the logger's real rate, e.g. 500 Hz for 498.7 Hz, does not tilt it). A long step
into sample i is a gap if the median of r over up to ``WINDOW`` samples after it (i+1 ... i+5) minus the
median over up to ``WINDOW`` samples before it (i-6 ... i-2) exceeds ``SHIFT_FACTOR`` * P. The two stamps
next to the step (i-1, i) are left out, as the early and late stamps that make a jittery long step would
bias the medians, unless a window has nothing else. Windows stop at the log's ends and at the gaps found
so far, so gaps a sample or a few apart are each found: the test runs in passes; in each, of the long steps
that pass it, those that are the longest within ``WINDOW`` + 1 samples are gaps (a clock shift seen from
several nearby long steps happened at the longest: a late stamp just before a pause is not a second gap),
and the others are tested again with the windows stopping at the new gaps, until no step passes. So one
missing sample (a shift of P) is a gap under +-20 % stamp jitter too, and a pause or a clock jump always
is; under +-30 % uniform jitter about two samples in a million start a false gap.

The replays run a log sample after sample as if it were contiguous, so across a gap the chain's memory
(a delay line, a filter, the previous torque) and the offline velocity filter see a jump that did not
happen; the workbench leaves the samples around each gap out of its fits (``sysid.data.prepare``,
``ReplayConfig.gap_settle_s``) and the Newton replay drops the predictions of a window after a gap inside it.
"""

from __future__ import annotations

import warnings

import numpy as np

from legged_tendon.measurements.validate import RATE_TOL

GAP_FACTOR = 1.5  # a time step longer than this many sample periods may be a gap ...
SHIFT_FACTOR = 0.5  # ... if the clock after it stays shifted by more than this many periods
WINDOW = 5  # samples on each side of a step whose median clock residual is compared


def _window_medians(r: np.ndarray, cand: np.ndarray, bounds: np.ndarray, side: int) -> np.ndarray:
    """(K,) median of ``r`` over up to ``WINDOW`` samples after (``side`` = +1: cand + 1 ... cand + WINDOW) or
    before (``side`` = -1: cand - 1 - WINDOW ... cand - 2) each step into ``cand``, kept inside [the last bound
    before cand, the first bound after it) (a bound is a sample index that starts a new segment; the log's
    ends bound too). The two samples next to the step (cand - 1, cand) are left out, since the stamps that
    make a long step are the ones most likely early and late; a window that would be empty without it
    takes that sample alone. NaN residuals are ignored; an all-NaN window gives NaN (not a gap)."""
    T = r.size
    ends = np.concatenate(([0], bounds, [T]))  # 0 < cand < T
    lo = ends[np.searchsorted(ends, cand, side="left") - 1]  # the last bound before cand (cand itself excluded)
    hi = ends[np.searchsorted(ends, cand, side="right")]  # the first bound after cand
    offsets = np.arange(1, WINDOW + 1) if side > 0 else np.arange(-WINDOW - 1, -1)
    nearest = cand if side > 0 else cand - 1  # in [lo, hi) always
    idx = cand[:, None] + offsets[None, :]
    keep = (idx >= lo[:, None]) & (idx < hi[:, None])
    vals = np.where(keep, r[np.clip(idx, 0, T - 1)], np.nan)
    empty = ~keep.any(axis=1)
    vals[empty, 0] = r[nearest[empty]]
    with warnings.catch_warnings():  # an all-NaN window (NaN stamps) gives NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(vals, axis=1)


def _leaders(idx: np.ndarray, step: np.ndarray, reach: int) -> np.ndarray:
    """(K,) bool: whether each step (at ascending sample indices ``idx``, lengths ``step`` in s) is the longest
    of those within ``reach`` samples of it (the earlier one on a tie): where a clock shift is seen from
    several nearby steps, the longest is where it happened."""
    lead = np.ones(idx.size, dtype=bool)
    for m in range(1, min(reach, idx.size - 1) + 1):
        near = idx[m:] - idx[:-m] <= reach  # pairs (k, k + m)
        first = step[:-m] >= step[m:]
        lead[m:] &= ~(near & first)
        lead[:-m] &= ~(near & ~first)
    return lead


def gap_starts(time: np.ndarray, rate_hz: float, factor: float = GAP_FACTOR) -> np.ndarray:
    """Indices i (1 <= i < T) of the first sample after each gap, ascending.

    Args:
        time: (T,) sample times, s.
        rate_hz: the nominal sample rate, Hz (P = 1 / rate_hz).
        factor: a step time[i] - time[i-1] longer than ``factor`` * P is looked at; it is a gap if the
            clock stays shifted by more than ``SHIFT_FACTOR`` * P after it (see the module docstring).
    """
    t = np.asarray(time, dtype=np.float64)
    if t.size < 2:
        return np.zeros(0, dtype=np.int64)
    period = 1.0 / float(rate_hz)
    dt = np.diff(t)
    cand = (np.flatnonzero(dt > factor * period) + 1).astype(np.int64)
    if not cand.size:
        return cand
    finite = dt[np.isfinite(dt)]
    measured = float(np.median(finite)) if finite.size else period
    measured = min(max(measured, (1.0 - RATE_TOL) * period), (1.0 + RATE_TOL) * period)
    r = (t - t[0]) - np.arange(t.size) * measured  # the clock's residual, s
    step = dt[cand - 1]  # s
    gaps = np.zeros(0, dtype=np.int64)
    pending = np.ones(cand.size, dtype=bool)
    while pending.any():  # each pass accepts at least one step, so this ends
        todo = np.flatnonzero(pending)
        shift = _window_medians(r, cand[todo], gaps, +1) - _window_medians(r, cand[todo], gaps, -1)
        over = todo[shift > SHIFT_FACTOR * period]
        if not over.size:
            break
        accept = over[_leaders(cand[over], step[over], WINDOW + 1)]
        gaps = np.union1d(gaps, cand[accept]).astype(np.int64)
        pending[accept] = False
    return gaps


def gaps_before(time: np.ndarray, rate_hz: float, factor: float = GAP_FACTOR) -> np.ndarray:
    """(T,) number of gaps at or before each sample: samples i and j > i are contiguous iff the counts agree.

    ``time`` in s, ``rate_hz`` in Hz; gaps as in :func:`gap_starts`."""
    count = np.zeros(np.size(time), dtype=np.int64)
    count[gap_starts(time, rate_hz, factor)] = 1
    return np.cumsum(count)


def describe_gaps(time: np.ndarray, starts: np.ndarray) -> str:
    """One phrase: how many gaps, the longest (s) and where it starts (s from the log's start)."""
    t = np.asarray(time, dtype=np.float64)
    lengths = t[starts] - t[starts - 1]
    k = int(np.argmax(lengths))
    return (f"{starts.size} gap(s) in time (longest {lengths[k]:.4g} s, after t = {t[starts[k] - 1] - t[0]:.4g} s)")
