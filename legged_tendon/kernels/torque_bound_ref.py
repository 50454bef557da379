"""NumPy reference of the velocity-dependent torque bound (paper Sec. 2.3-2.4), float64.

Every bound is an interval [lo, hi] (N*m). Joint space, per joint with ratio k, power limit P (W),
motor peak torque tau_pk (N*m), motor no-load speed w_max (rad/s), signed joint speed qd (rad/s):
    paper:            hi = min(P k^2 / (|qd| + eps), k tau_pk),  lo = -hi   (eq. 19 + peak torque)
    power_conserving: hi = min(P / (|qd| + eps), k tau_pk),      lo = -hi   (theta_dot_m = k qd)
    dc_motor:         hi = k tau_pk min(1, 1 - k qd / w_max)                (four-quadrant torque-speed
                      lo = -k tau_pk min(1, 1 + k qd / w_max)                line: back-EMF / peak current)
    static:           hi = k tau_pk,  lo = -hi                              (baseline; dtau ignored)
    then hi -= k d, lo += k d with d = |dtau| ("abs") or dtau ("signed", paper literal); an empty
    interval collapses to its midpoint; both ends are capped at +-k tau_pk. A non-finite qd, dtau or
    eps, or eps <= 0, gives [0, 0].
Motor space (per leg, A = diag(k) J_m2j, joint box [lo_j, hi_j], centre c = (lo_j + hi_j) / 2,
half-width h = (hi_j - lo_j) / 2; non-finite ends are taken as 0, an inverted box collapses to its
midpoint):
    abs:       hi_m[j] = sum_i max(Ainv_ji hi_j,i, Ainv_ji lo_j,i), lo_m[j] = sum_i min(...)
               (the bounding box of the pre-image A^-1(box); = |A^-1| b for a symmetric box)
    inscribed: centre A^-1 c, half-width min_{i: A_ij != 0} h_i / sum_j' |A_ij'|
               (A maps the motor box inside the joint box)
    then both ends are capped at +-(motor peak torque).
Clip and penalty: u = clip(tau, lo, hi); penalty = distance of tau outside centre +- soft * half-width
(= max(|tau| - soft b, 0) for [-b, b]); a non-finite tau clips as 0 and costs the width hi - lo.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.kernels.transmission_ref import leg_stack


def joint_torque_bound(qd: np.ndarray, dtau: np.ndarray, k: np.ndarray, p_limit: np.ndarray,
                       peak: np.ndarray, w_max: np.ndarray, eps: np.ndarray | float, mode: str,
                       delta_sign: str = "abs") -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the safe joint torque for (N, D) qd and dtau; per-joint parameters broadcast (D,); eps
    scalar or (N,)."""
    qd = np.asarray(qd, dtype=np.float64)
    dtau = np.asarray(dtau, dtype=np.float64)
    eps = np.asarray(eps, dtype=np.float64)
    eps = eps[:, None] if eps.ndim == 1 else eps
    if delta_sign not in ("abs", "signed"):
        raise ValueError(f"delta_sign: expected 'abs' or 'signed', got {delta_sign!r}")
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        aqd = np.abs(qd)
        cap = k * peak + 0.0 * aqd
        cap = np.where(np.isfinite(cap), cap, 0.0)  # (qd non-finite: masked below)
        if mode == "paper":
            hi = np.minimum(p_limit * k**2 / (aqd + eps), cap)
            lo = -hi
        elif mode == "power_conserving":
            hi = np.minimum(p_limit / (aqd + eps), cap)
            lo = -hi
        elif mode == "dc_motor":
            r = k * qd / w_max
            hi = cap * np.minimum(1.0, 1.0 - r)
            lo = -cap * np.minimum(1.0, 1.0 + r)
        elif mode == "static":
            hi, lo = cap.copy(), -cap
        else:
            raise ValueError(f"mode: unknown bound mode {mode!r}")
        d = np.abs(dtau) if delta_sign == "abs" else dtau
        if mode == "static":
            d = 0.0 * d
        hi = hi - k * d
        lo = lo + k * d
        empty = lo > hi
        mid = 0.5 * (lo + hi)
        lo, hi = np.where(empty, mid, lo), np.where(empty, mid, hi)
        lo, hi = np.clip(lo, -cap, cap), np.clip(hi, -cap, cap)
    bad = ~(np.isfinite(qd) & np.isfinite(dtau) & np.isfinite(eps) & (eps > 0.0))
    return np.where(bad, 0.0, lo), np.where(bad, 0.0, hi)


def ordered(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) with non-finite ends taken as 0 and inverted intervals collapsed to their midpoint."""
    lo = np.where(np.isfinite(lo), lo, 0.0)
    hi = np.where(np.isfinite(hi), hi, 0.0)
    empty = lo > hi
    mid = 0.5 * (lo + hi)
    return np.where(empty, mid, lo), np.where(empty, mid, hi)


def motor_torque_bound(b_j: np.ndarray, A: np.ndarray, peak_m: np.ndarray, mapping: str = "abs",
                       num_legs: int = 2, b_j_lo: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the motor-space bound, (N, L*M) each, from the joint box [b_j_lo, b_j] (N, L*M)
    (``b_j_lo`` None: -b_j)."""
    mats = leg_stack(A, num_legs)
    hi_in = np.asarray(b_j, dtype=np.float64)
    lo_in = -hi_in if b_j_lo is None else np.asarray(b_j_lo, dtype=np.float64)
    lo_in, hi_in = ordered(lo_in, hi_in)
    n = hi_in.shape[0]
    L, M, _ = mats.shape
    hj, lj = hi_in.reshape(n, L, M), lo_in.reshape(n, L, M)
    inv = np.linalg.inv(mats)
    c = 0.5 * (hj + lj)  # centre and half-width of the joint box
    h = 0.5 * (hj - lj)
    cm = np.einsum("lji,nli->nlj", inv, c)  # A^-1 c: the image of the box centre
    if mapping == "abs":
        # sum_i max(Ainv_ji hi_i, Ainv_ji lo_i) = (A^-1 c)_j + (|A^-1| h)_j, and min(...) likewise with -
        hm = np.einsum("lji,nli->nlj", np.abs(inv), h)
    elif mapping == "inscribed":
        rows = np.abs(mats).sum(axis=-1)  # (L, M)
        share = h / rows[None]  # (N, L, M) per joint i
        mask = mats != 0.0  # (L, i, j)
        cand = np.where(mask[None], share[..., :, None], np.inf)  # (N, L, i, j)
        hm = cand.min(axis=2)
    else:
        raise ValueError(f"mapping: unknown box mapping {mapping!r}")
    lo, hi = cm - hm, cm + hm
    peak = np.tile(np.asarray(peak_m, dtype=np.float64), L)
    lo, hi = lo.reshape(n, L * M), hi.reshape(n, L * M)
    return np.clip(lo, -peak, peak), np.clip(hi, -peak, peak)


def clip_torque(tau: np.ndarray, bound: np.ndarray, bound_lo: np.ndarray | None = None) -> np.ndarray:
    """Clip tau into [bound_lo, bound] elementwise (``bound_lo`` None: -bound), N*m; a non-finite tau clips as 0."""
    lo, hi = ordered(-np.asarray(bound) if bound_lo is None else bound_lo, bound)
    t = np.where(np.isfinite(tau), tau, 0.0)
    return np.clip(t, lo, hi)


def soft_limit_excess(tau: np.ndarray, bound: np.ndarray, soft: float,
                      bound_lo: np.ndarray | None = None) -> np.ndarray:
    """Per element: distance of tau outside centre +- soft * half-width of [bound_lo, bound], N*m (a non-finite
    tau: the width bound - bound_lo)."""
    lo, hi = ordered(-np.asarray(bound) if bound_lo is None else bound_lo, bound)
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo)
    with np.errstate(invalid="ignore"):
        out = np.maximum(np.abs(tau - c) - soft * h, 0.0)
    return np.where(np.isfinite(tau), out, hi - lo)


def soft_limit_penalty(tau: np.ndarray, bound: np.ndarray, soft: float,
                       bound_lo: np.ndarray | None = None) -> np.ndarray:
    """Sum over joints of ``soft_limit_excess`` per env, N*m (paper eq. 31 for a symmetric bound:
    sum_i max(|tau_i| - soft * bound_i, 0))."""
    return soft_limit_excess(tau, bound, soft, bound_lo).sum(axis=1)


def bound_metrics(tau_j: np.ndarray, qd: np.ndarray, tau_j_safe: np.ndarray,
                  tau_j_safe_lo: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(over-the-bound flag: tau_j outside [tau_j_safe_lo, tau_j_safe] (lo None: -tau_j_safe) or any of them
    non-finite; instantaneous joint power tau_j qd in W)."""
    lo = -np.asarray(tau_j_safe) if tau_j_safe_lo is None else np.asarray(tau_j_safe_lo)
    with np.errstate(invalid="ignore"):
        over = (tau_j > tau_j_safe) | (tau_j < lo)
    bad = ~(np.isfinite(tau_j) & np.isfinite(tau_j_safe) & np.isfinite(lo))
    return over | bad, tau_j * qd
