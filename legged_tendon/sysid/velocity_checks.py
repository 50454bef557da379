"""Plausibility of the logged velocities: qd against dq/dt, m_vel against d(m_pos)/dt.

A logger that writes a joint velocity in deg/s or rpm, or with the opposite sign of its angle, passes the
schema (velocities have no range limit) but breaks the replay: the controller's bound (P k^2 / |qd|) is
recomputed from the logged qd, and ``--velocity logged`` feeds it to the effects. The least-squares slope of
the logged velocity on the central difference of its angle is about 1 for any sensor filter that passes the
motion's frequencies; a slope near 180/pi says deg/s, near 60/(2 pi) rpm.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.measurements import Log
from legged_tendon.sysid.log_checks import DEG, joints_phrase, span_phrase

RPM = 60.0 / (2.0 * np.pi)
FIT_R2 = 0.8  # share of the velocity's variance the scaled difference must explain before a factor is a unit
UNIT_R2 = 0.5  # the same for a factor of a named unit (deg/s, rpm): a motor velocity with tendon stretch in it
PAIRS = (("qd", "q"), ("m_vel", "m_pos"))


def velocity_slopes(time: np.ndarray, angle: np.ndarray, vel: np.ndarray) -> list[tuple[int, float, float]]:
    """(column, slope of vel on d(angle)/dt, R^2 of vel on that multiple) for the columns that move.

    Args:
        time: (T,) s.
        angle: (T, D) rad.
        vel: (T, D) as logged (rad/s expected).

    The central difference divides by the samples' own time step, so a gap widens it (a few wrong samples in a
    least-squares slope) but does not scale it.
    """
    if len(time) < 5:
        return []
    x_all = (angle[2:] - angle[:-2]) / (time[2:] - time[:-2])[:, None]
    y_all = vel[1:-1]
    out = []
    for j in range(angle.shape[1]):
        x, y = x_all[:, j], y_all[:, j]
        good = np.isfinite(x) & np.isfinite(y)
        x, y = x[good], y[good]
        if len(x) < 20 or np.std(x) < 1e-2:  # (rad/s) a joint that does not move says nothing
            continue
        slope = float(x @ y / (x @ x))
        den = float(y @ y)
        out.append((j, slope, 1.0 - float(np.sum((y - slope * x) ** 2)) / den if den > 0 else 0.0))
    return out


def _what(slope: float, r2: float) -> str | None:
    if slope < -0.5:
        return "sign convention opposite to the angle's?"
    for factor, unit in ((DEG, "deg/s"), (RPM, "rpm")):
        if abs(slope - factor) < 0.2 * factor and r2 >= UNIT_R2:
            return f"logged in {unit} instead of rad/s?"
    if r2 >= FIT_R2 and (slope > 2.0 or slope < 0.5):
        return "another unit or scale than rad/s?"
    return None


def velocity_warnings(log: Log, src: str, skip: frozenset[str] = frozenset()) -> list[str]:
    """One sentence per velocity channel (``skip``: channels that were not logged but filled) whose columns are a
    unit or sign slip of their angle's rate, grouped by what the slip looks like."""
    out = []
    for vel, ang in PAIRS:
        if vel in skip or ang in skip or vel not in log or ang not in log:
            continue
        found: dict[str, list[tuple[int, float]]] = {}
        for j, slope, r2 in velocity_slopes(log.time, log[ang], log[vel]):
            what = _what(slope, r2)
            if what:
                found.setdefault(what, []).append((j, slope))
        for what, items in found.items():
            why = " (the controller's bound is recomputed from the logged qd)" if vel == "qd" else ""
            out.append(f"{src}: {vel} of {joints_phrase(log, items)} is {span_phrase(items)} x d{ang}/dt (about 1 "
                       f"expected): {what}{why}")
    return out
