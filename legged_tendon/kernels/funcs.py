"""Warp building blocks shared by the single-stage kernels and the fused actuator chain.

All per-leg maps run one thread per (env, leg); arrays are (N, L*M) and matrices (L, M, M).
Mode codes match ``torque_bound_ref``: BOUND_* and MAP_*.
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
                eps: float, mode: int, signed_delta: int) -> float:
    """Safe joint torque magnitude (N*m) at joint velocity qd (rad/s) and torque error dtau (N*m)."""
    aqd = wp.abs(qd)
    cap = k * peak
    if mode == BOUND_PAPER:
        cap = wp.min(p_limit * k * k / (aqd + eps), cap)
    elif mode == BOUND_POWER_CONSERVING:
        cap = wp.min(p_limit / (aqd + eps), cap)
    elif mode == BOUND_DC_MOTOR:
        cap = cap * wp.max(1.0 - k * aqd / w_max, 0.0)
    d = wp.abs(dtau)
    if signed_delta != 0:
        d = dtau
    if mode == BOUND_STATIC:
        d = 0.0
    return wp.max(cap - k * d, 0.0)


@wp.func
def motor_bound(b_j: wp.array2d(dtype=float), env: int, leg: int, j: int, M: int,
                abs_a_inv: wp.array3d(dtype=float), a: wp.array3d(dtype=float),
                row_abs_sum: wp.array2d(dtype=float), peak_m: float, mapping: int) -> float:
    """Motor-space torque bound of motor j from the joint bound box b_j (N*m)."""
    out = float(0.0)
    if mapping == MAP_ABS:
        for i in range(M):
            out += abs_a_inv[leg, j, i] * b_j[env, leg * M + i]
    else:
        out = float(1.0e30)
        for i in range(M):
            if a[leg, i, j] != 0.0:
                out = wp.min(out, b_j[env, leg * M + i] / row_abs_sum[leg, i])
    return wp.min(out, peak_m)
