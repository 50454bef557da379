"""Sensor resolution read from a log: the quantisation step of each logged column and what it means for the
replay's output channels.

An encoder or an ADC writes values on a lattice (multiples of one step L); its rounding error is a noise of
standard deviation L / sqrt(12) that no effect explains. A residual structure smaller than that (e.g. a few
1e-5 rad in the motor-encoder error of a 2^14-count encoder) is below what the sensor can tell, so the
residual analysis does not report it as something left to explain (``sysid.residual_analysis``).

:func:`quantum` finds L from the values alone: the largest of the smallest gaps between distinct values on
whose lattice nearly every sample lies (else 0: not quantised, or too fine to tell). :func:`output_resolution`
turns the raw columns' steps into the rounding noise of the replay's channels: tau_m and tau_j from their own
columns, the encoder error enc_err = m_pos - A^T q (motor side) from the motor encoder's step and the joint
encoders' steps seen through A^T.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

LATTICE_TOL = 0.05     # a value is on the lattice when it is within 5 % of a step of a lattice point
LATTICE_SHARE = 0.9    # share of the samples that must be on it for a column to count as quantised


def quantum(x: np.ndarray) -> float:
    """Quantisation step of the values ``x`` (their unit), or 0.0 when they are not on a lattice.

    Candidates are the smallest gaps between distinct values; the step is the largest candidate whose
    lattice (through the most frequent value) holds at least ``LATTICE_SHARE`` of the samples within
    ``LATTICE_TOL`` of a step. A few values off the lattice (interpolated dropouts) do not change it.
    """
    v = np.asarray(x, dtype=np.float64)
    v = v[np.isfinite(v)]
    u, counts = np.unique(v, return_counts=True)
    if u.size < 3:
        return 0.0
    d = np.diff(u)
    d = d[d > 1e-12 * max(float(np.max(np.abs(u))), 1e-300)]  # rounding twins (k L computed twice) are no gap
    if d.size == 0:
        return 0.0
    anchor = u[int(np.argmax(counts))]
    gaps: list[float] = []
    for g in np.sort(d):  # distinct gap sizes (within 1e-6), the 8 smallest
        if not gaps or g > gaps[-1] * (1.0 + 1e-6):
            gaps.append(float(g))
            if len(gaps) == 8:
                break
    for g in gaps[::-1]:
        r = (v - anchor) / g
        if float(np.mean(np.abs(r - np.round(r)) < LATTICE_TOL)) >= LATTICE_SHARE:
            return float(g)
    return 0.0


def output_resolution(columns: dict[str, np.ndarray], channels: Iterable[str],
                      to_motor: Callable[[np.ndarray], np.ndarray]) -> dict[str, np.ndarray]:
    """Standard deviation of the rounding noise per replay channel and column (0: no lattice found).

    Args:
        columns: raw logged channels, (T, D) each: "tau_m", "tau_j", "m_pos" (rad, motor side) and "q" (rad)
            where logged.
        channels: the replay's channels ("tau_m", "tau_j", "enc_err").
        to_motor: q (N, D) -> motor-side positions A^T q (N, D), linear.
    """
    out: dict[str, np.ndarray] = {}
    for c in channels:
        if c == "enc_err":
            if "m_pos" not in columns or "q" not in columns:
                continue
            Lm = np.array([quantum(col) for col in columns["m_pos"].T])
            Lq = np.array([quantum(col) for col in columns["q"].T])
            seen = to_motor(np.diag(Lq))  # row j: joint j's step on every motor
            out[c] = np.sqrt((Lm**2 + np.sum(seen**2, axis=0)) / 12.0)
        elif c in columns:
            out[c] = np.array([quantum(col) for col in columns[c].T]) / np.sqrt(12.0)
    return out
