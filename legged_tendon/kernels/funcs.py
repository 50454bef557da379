"""Warp building blocks shared by the single-stage kernels and the fused actuator chain.

All per-leg maps run one thread per (env, leg); arrays are (N, L*M) and matrices (L, M, M).
Mode codes match ``torque_bound_ref``: BOUND_* and MAP_*.

Bounds are intervals [lo, hi] (N*m). The symmetric modes (paper, power_conserving, static) give
lo = -hi; the four-quadrant DC-motor line gives an interval that need not contain 0. Non-finite
inputs are neutralised here (see ``docs/model.md`` §6): a joint bound with an unknown speed, torque
error or regulariser is [0, 0]; a non-finite end of a box is taken as 0; an inverted interval
(lo > hi) collapses to its midpoint; a non-finite command clips as 0 and costs the interval's width.
"""

from __future__ import annotations

import warp as wp

BOUND_PAPER = wp.constant(0)
BOUND_POWER_CONSERVING = wp.constant(1)
BOUND_DC_MOTOR = wp.constant(2)
BOUND_STATIC = wp.constant(3)
MAP_ABS = wp.constant(0)
MAP_INSCRIBED = wp.constant(1)


@wp.func
def leg_row(mat: wp.array3d(dtype=float), leg: int, i: int, x: wp.array2d(dtype=float), env: int, M: int) -> float:
    """Row i of mat[leg] times x[env, leg*M : leg*M+M]."""
    s = float(0.0)
    for j in range(M):
        s += mat[leg, i, j] * x[env, leg * M + j]
    return s


@wp.func
def joint_bound(qd: float, dtau: float, k: float, p_limit: float, peak: float, w_max: float,
                eps: float, mode: int, signed_delta: int):
    """Safe joint torque interval (lo, hi), N*m, at signed joint velocity qd (rad/s) and torque error
    dtau (N*m).

    Capacity: symmetric +-cap (paper, power_conserving, static) or the four-quadrant DC-motor line
    hi = k tau_pk min(1, 1 - k qd / w_max), lo = -k tau_pk min(1, 1 + k qd / w_max); then the error
    margin k d comes off both ends (d = |dtau|, or dtau when signed_delta; none for static), an empty
    interval collapses to its midpoint, and both ends are capped at +-k tau_pk. A non-finite qd, dtau
    or eps, or eps <= 0, gives (0, 0).
    """
    if not (wp.isfinite(qd) and wp.isfinite(dtau) and wp.isfinite(eps)) or eps <= 0.0:
        return 0.0, 0.0
    cap = k * peak
    hi = cap
    lo = -cap
    if mode == BOUND_PAPER:
        hi = wp.min(p_limit * k * k / (wp.abs(qd) + eps), cap)
        lo = -hi
    elif mode == BOUND_POWER_CONSERVING:
        hi = wp.min(p_limit / (wp.abs(qd) + eps), cap)
        lo = -hi
    elif mode == BOUND_DC_MOTOR:
        r = k * qd / w_max
        hi = cap * wp.min(1.0, 1.0 - r)
        lo = -cap * wp.min(1.0, 1.0 + r)
    d = wp.abs(dtau)
    if signed_delta != 0:
        d = dtau
    if mode == BOUND_STATIC:
        d = 0.0
    hi = hi - k * d
    lo = lo + k * d
    if lo > hi:
        mid = 0.5 * (lo + hi)
        lo = mid
        hi = mid
    return wp.clamp(lo, -cap, cap), wp.clamp(hi, -cap, cap)


@wp.func
def finite_or_zero(x: float) -> float:
    """x, or 0 if x is NaN or infinite."""
    if wp.isfinite(x):
        return x
    return 0.0


@wp.func
def ordered(lo: float, hi: float):
    """(lo, hi) with non-finite ends taken as 0 and an inverted interval collapsed to its midpoint."""
    a = finite_or_zero(lo)
    b = finite_or_zero(hi)
    if a > b:
        mid = 0.5 * (a + b)
        a = mid
        b = mid
    return a, b


@wp.func
def lower_end(lo: wp.array2d(dtype=float), hi: wp.array2d(dtype=float), env: int, c: int, symmetric: int) -> float:
    """The lower end of an interval stored as (lo, hi) arrays, or -hi for a symmetric one (lo not read)."""
    if symmetric != 0:
        return -hi[env, c]
    return lo[env, c]


@wp.func
def clip_command(t: float, lo: float, hi: float) -> float:
    """t clipped into [lo, hi]; a non-finite t clips as 0 (into [lo, hi])."""
    return wp.clamp(finite_or_zero(t), lo, hi)


@wp.func
def soft_excess(t: float, lo: float, hi: float, soft: float) -> float:
    """Distance of the unclipped command t outside the soft interval centre +- soft * half-width (N*m);
    = max(|t| - soft b, 0) for [lo, hi] = [-b, b]. A non-finite t costs the interval's width hi - lo."""
    if not wp.isfinite(t):
        return hi - lo
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo)
    return wp.max(wp.abs(t - c) - soft * h, 0.0)
