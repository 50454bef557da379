"""Per-leg Warp functions on register vectors, generated for M joints per leg.

A leg's M signals are one ``vec`` (a Warp vector of length M, held in registers); the loops over the
leg's joints are unrolled because M is a compile-time constant. The fused actuator chain
(``actuator.chain_kernel``) and the single-stage kernels (``error_model``, ``torque_bound``) call the
same functions, so the error model and the motor-space interval have one Warp definition. Matrices are
(L, M, M) device arrays, per-column arrays (N, L*M) or (L*M,), leg-major.

No ``from __future__ import annotations`` here: the generated functions annotate with the closure's
vector type, which Warp must see as an object.
"""

import functools
from dataclasses import dataclass
from typing import Any

import warp as wp

from legged_tendon.kernels.funcs import MAP_ABS


@dataclass(frozen=True)
class LegFuncs:
    """The functions for M joints per leg (see ``leg_funcs``)."""

    M: int
    vec: Any        # wp.types.vector(length=M, dtype=float)
    row: Any        # row(mat, leg, i, x) -> float: row i of mat[leg] times x
    get: Any        # get(a, env, base) -> vec: a[env, base : base + M]
    put: Any        # put(a, env, base, x): a[env, base : base + M] = x
    error_leg: Any  # error model of one leg (docstring below)
    motor_box: Any  # motor-space interval of one motor (docstring below)


@functools.cache
def leg_funcs(M: int) -> LegFuncs:
    """The per-leg functions for M joints per leg (cached: one set per M)."""
    if M < 1:
        raise ValueError(f"joints per leg: expected >= 1, got {M}")
    vec = wp.types.vector(length=M, dtype=float)

    @wp.func
    def row(mat: wp.array3d(dtype=float), leg: int, i: int, x: vec) -> float:
        s = float(0.0)
        for j in range(wp.static(M)):
            s += mat[leg, i, j] * x[j]
        return s

    @wp.func
    def get(a: wp.array2d(dtype=float), env: int, base: int) -> vec:
        x = vec()
        for i in range(wp.static(M)):
            x[i] = a[env, base + i]
        return x

    @wp.func
    def put(a: wp.array2d(dtype=float), env: int, base: int, x: vec):
        for i in range(wp.static(M)):
            a[env, base + i] = x[i]

    @wp.func
    def error_leg(env: int, leg: int, a_invT: wp.array3d(dtype=float), m_c: vec, m_t: vec, j_c: vec, tau_m: vec,
                  lam: wp.array2d(dtype=float), K: float, r_m: wp.array(dtype=float), stage: wp.array(dtype=int),
                  upstream: wp.array(dtype=int), e1: wp.array2d(dtype=float), e2: wp.array2d(dtype=float),
                  dtau_e: wp.array2d(dtype=float), dtau: wp.array2d(dtype=float)) -> vec:
        """Tendon-elasticity and motor-error terms of one (env, leg) (``error_model_ref``): motor-encoder
        positions m_c and targets m_t (rad), joint encoders j_c (rad), previous motor torque tau_m (N*m),
        K (N/m), pulley radii r_m (m, by joint of the leg); writes e1, e2 (rad), dtau_e, dtau (N*m) and
        returns dtau. Upstream joints must precede cascaded ones."""
        base = leg * wp.static(M)
        e_up = vec()
        out = vec()
        for i in range(wp.static(M)):
            qc = row(a_invT, leg, i, m_c)
            qt = row(a_invT, leg, i, m_t)
            s = stage[i]
            ei = float(0.0)
            de = float(0.0)
            if s >= 1:
                ei = qc - j_c[i]
                de = K * ei * r_m[i] * r_m[i]
            if s == 2:
                u = upstream[i]
                eu = e_up[u]
                ei = ei + eu
                de = K * (eu * r_m[u] * r_m[u] + ei * r_m[i] * r_m[i])
            e_up[i] = ei
            c = base + i
            d = de + lam[env, c] * tau_m[i]
            e1[env, c] = ei
            e2[env, c] = qt - qc
            dtau_e[env, c] = de
            dtau[env, c] = d
            out[i] = d
        return out

    @wp.func
    def motor_box(lo_j: vec, hi_j: vec, leg: int, j: int, a_inv: wp.array3d(dtype=float),
                  a: wp.array3d(dtype=float), row_abs_sum: wp.array2d(dtype=float), peak_m: float, mapping: int):
        """Motor-space interval (lo, hi) of motor j from the joint box [lo_j, hi_j] (N*m; finite, lo <= hi:
        see ``funcs.ordered``), capped at +-peak_m.

        abs (mapping 0): the bounding box of the pre-image A^-1(box): hi = sum_i max(Ainv_ji hi_i, Ainv_ji
        lo_i), lo = sum_i min(...). inscribed: centre A^-1 c (c the joint box's centre), half-width min over
        joints i driven by motor j of h_i / sum_j' |A_ij'| (h the joint box's half-width).
        """
        lo = float(0.0)
        hi = float(0.0)
        if mapping == MAP_ABS:
            for i in range(wp.static(M)):
                w = a_inv[leg, j, i]
                x = w * hi_j[i]
                y = w * lo_j[i]
                hi += wp.max(x, y)
                lo += wp.min(x, y)
        else:
            c = float(0.0)
            half = float(1.0e30)
            for i in range(wp.static(M)):
                c += a_inv[leg, j, i] * (0.5 * (hi_j[i] + lo_j[i]))
                if a[leg, i, j] != 0.0:
                    half = wp.min(half, (0.5 * (hi_j[i] - lo_j[i])) / row_abs_sum[leg, i])
            lo = c - half
            hi = c + half
        return wp.clamp(lo, -peak_m, peak_m), wp.clamp(hi, -peak_m, peak_m)

    return LegFuncs(M, vec, row, get, put, error_leg, motor_box)
