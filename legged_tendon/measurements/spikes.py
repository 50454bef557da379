"""Spikes and encoder wraps: single-sample glitches of a real sensor, found before the fits see them.

A robot's sensor bus now and then delivers one wrong value (a bit error, a torque sensor's ADC glitch, a
packet from another joint): a sample far from both neighbours that the next sample forgets. One such
value of 1e4 N*m among thousands of samples dominates a least-squares fit. :func:`blank_spikes` finds them
per column and sets them to NaN, so that the dropout path (``dropouts.fill_dropouts``) interpolates them
for the replays' memories and the workbench leaves the samples around them out of its fits.

A sample is a spike when it differs from the running median of ``SPIKE_WINDOW`` samples around it (a
median keeps steps and ramps, and forgets pulses of up to ``SPIKE_WINDOW // 2`` samples) by more than
``SPIKE_SIGMAS`` robust standard deviations of that difference *and* by more than ``SPIKE_RANGE_SHARE`` of
the column's robust range (1st to 99th percentile), and when the samples just before and just after it
agree with each other (within ``RETURN_SHARE`` of its deviation: a jump that then decays is not one) and
change by less than 1 / ``STEEP`` of it from sample to sample (a smooth narrow pulse is not one). A column in which more than ``MAX_SPIKE_SHARE`` of the
samples would count is left as it is: short pulses are then part of its signal, not glitches.

A single-turn encoder reports its angle modulo one turn: every value lies in one 2*pi interval and the
column jumps by about 2*pi where the angle passes its end. :func:`unwrap_encoders` makes such columns of
``q`` and ``m_pos`` continuous (numpy's unwrap). A multi-turn channel (values beyond one turn) is not
touched. The input log is never modified.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from legged_tendon.measurements.log import Log
from legged_tendon.measurements.schema import CHANNELS, component_names

SPIKE_WINDOW = 5  # samples in the running median (pulses of up to 2 samples are glitches)
SPIKE_SIGMAS = 10.0  # a spike differs from the running median by more than this many robust sigmas ...
SPIKE_RANGE_SHARE = 0.25  # ... and by more than this share of the column's 1st-99th percentile range
RETURN_SHARE = 0.1  # ... and its neighbours on either side differ by less than this share of its deviation
STEEP = 3.0  # ... and it deviates by more than this many times the steepest step beside it (not a smooth pulse)
MAX_SPIKE_SHARE = 0.01  # a column with more would-be spikes than this share is left as it is
SPIKE_CHANNELS = ("q", "m_pos", "tau_m", "tau_j", "tau_cmd")  # not velocities: narrow pulses are physical there
WRAP_CHANNELS = ("q", "m_pos")
TURN = 2.0 * np.pi


def find_spikes(x: np.ndarray, window: int = SPIKE_WINDOW, sigmas: float = SPIKE_SIGMAS,
                range_share: float = SPIKE_RANGE_SHARE, max_share: float = MAX_SPIKE_SHARE) -> np.ndarray:
    """(T,) bool mask of the spikes of one column ``x`` (T,) (NaN samples are never spikes; see the module)."""
    x = np.asarray(x, dtype=np.float64)
    T = x.shape[0]
    out = np.zeros(T, dtype=bool)
    finite = np.isfinite(x)
    if T < 2 * window or finite.sum() < 2 * window:
        return out
    xf = np.where(finite, x, np.interp(np.arange(T), np.flatnonzero(finite), x[finite]))
    h = window // 2
    padded = np.concatenate([np.full(h, xf[0]), xf, np.full(h, xf[-1])])
    r = xf - np.median(sliding_window_view(padded, window), axis=1)
    sigma = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    lo, hi = np.percentile(xf, [1.0, 99.0])
    floor = 1e-9 * max(1.0, float(np.max(np.abs(xf))))  # a constant column: any different value is a spike
    thr = max(sigmas * sigma, range_share * float(hi - lo), floor)
    out = (np.abs(r) > thr) & finite
    # a glitch is forgotten at once: the samples on either side of its run agree with each other (a jump
    # that then decays, such as a filtered velocity after an impact, is signal)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], out.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):  # run out[a:b]
        before = xf[a - 1] if a > 0 else xf[b]
        after = xf[b] if b < T else before
        dev = float(np.max(np.abs(xf[a:b] - 0.5 * (before + after))))
        slope = float(np.max(np.abs(np.diff(xf[max(0, a - 3):a])), initial=0.0))
        slope = max(slope, float(np.max(np.abs(np.diff(xf[b:b + 3])), initial=0.0)))
        if b - a > h or abs(after - before) > RETURN_SHARE * dev or dev < STEEP * slope:
            out[a:b] = False
    if out.sum() > max_share * T:
        return np.zeros(T, dtype=bool)
    return out


def _unit(name: str) -> str:
    spec = CHANNELS.get(name)
    return f" {spec.unit}" if spec is not None and spec.unit not in ("", "1") else ""


def _fix_columns(log: Log, channels: tuple[str, ...], fix: Callable[[np.ndarray], tuple[np.ndarray, Any] | None]
                 ) -> tuple[dict[str, np.ndarray], list[tuple[str, int, Any]]]:
    """Run ``fix`` on every column (float64, (T,)) of ``channels``: it returns None (column kept) or (new
    column, info). Returns (the channels, the changed ones copied) and [("<channel> of <joint>", channel
    index, info)] per changed column."""
    names = log.meta.get("joint_names") or []
    chans = dict(log.channels)
    hits: list[tuple[str, int, Any]] = []
    for name in channels:
        arr = log.channels.get(name)
        if arr is None or arr.ndim != 2:
            continue
        new = None
        for j in range(arr.shape[1]):
            res = fix(np.asarray(arr[:, j], dtype=np.float64))
            if res is None:
                continue
            new = arr.astype(np.float64, copy=True) if new is None else new
            new[:, j], info = res
            comps = component_names(name, arr.shape[1], names)
            hits.append((f"{name} of {comps[j] if j < len(comps) else f'column {j}'}", j, info))
        if new is not None:
            chans[name] = new
    return chans, hits


def blank_spikes(log: Log, source: str = "", channels: tuple[str, ...] = SPIKE_CHANNELS) -> tuple[Log, str | None]:
    """(copy of ``log`` with NaN at each spike of ``channels``, a one-line description or None if none).

    A log without spikes is returned as it is (same object)."""
    src = source or str(log.meta.get("source", "log"))
    t = log.channels.get("time")

    def blank(x: np.ndarray) -> tuple[np.ndarray, tuple[float, float, int]] | None:
        mask = find_spikes(x)
        if not mask.any():
            return None
        i = int(np.flatnonzero(mask)[np.argmax(np.abs(x[mask]))])  # the largest, for the message
        when = float(t[i] - t[0]) if t is not None else float(i)
        return np.where(mask, np.nan, x), (float(x[i]), when, int(mask.sum()))

    chans, hits = _fix_columns(log, channels, blank)
    if not hits:
        return log, None
    hits.sort(key=lambda h: -abs(h[2][0]))
    shown = "; ".join(f"{w} = {v:.4g}{_unit(w.split(' of ')[0])} at t = {s:.4g} s" for w, _, (v, s, _) in hits[:3])
    more = f" and {len(hits) - 3} more column(s)" if len(hits) > 3 else ""
    total = sum(n for _, _, (_, _, n) in hits)
    msg = (f"{src}: {total} isolated spike(s) (a sample far from both neighbours, e.g. {shown}{more}) treated "
           "as dropouts")
    return Log(chans, dict(log.meta)), msg


def _unwrapped(x: np.ndarray, slack: float = 1e-3) -> tuple[np.ndarray, int] | None:
    """(the column unwrapped, its number of wraps) if it is a wrapped single-turn reading, else None."""
    good = np.isfinite(x)
    fin = x[good]
    if fin.size < 2:
        return None
    lo = -np.pi if fin.min() < -slack else 0.0  # the turn the readings lie in: [-pi, pi] or [0, 2 pi]
    one_turn = fin.min() >= lo - slack and fin.max() <= lo + TURN + slack
    jumps = int((np.abs(np.diff(fin)) > np.pi).sum())
    if not (one_turn and jumps):
        return None
    un = np.unwrap(fin)
    if ((un < lo - slack) | (un > lo + TURN + slack)).sum() <= SPIKE_WINDOW // 2:
        return None  # at most a glitch's few samples beyond the turn: blank_spikes' business, not a wrap
    out = x.copy()
    out[good] = un
    return out, jumps


def unwrap_encoders(log: Log, source: str = "", channels: tuple[str, ...] = WRAP_CHANNELS) -> tuple[Log, str | None]:
    """(copy of ``log`` with wrapped single-turn encoder columns unwrapped, a one-line note or None).

    A column is wrapped when all its values lie in one turn ([-pi, pi] or [0, 2*pi], 1 mrad of slack), it
    jumps by more than pi between two samples, and unwrapped it stays outside that turn for more samples
    than a spike lasts (``SPIKE_WINDOW // 2``). A log without one is returned as it is (same object)."""
    src = source or str(log.meta.get("source", "log"))
    chans, hits = _fix_columns(log, channels, _unwrapped)
    if not hits:
        return log, None
    notes = ", ".join(f"{w} ({n} wrap(s))" for w, _, n in hits)
    return Log(chans, dict(log.meta)), f"{src}: single-turn encoder reading(s) that wrap at one turn, unwrapped: {notes}"
