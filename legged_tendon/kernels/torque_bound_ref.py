"""NumPy reference of the velocity-dependent torque bound (paper Sec. 2.3-2.4), float64.

Joint space, per joint with ratio k, power limit P (W), motor peak torque tau_pk (N*m), motor
no-load speed w_max (rad/s), |qd| in rad/s:
    paper:            cap = min(P k^2 / (|qd| + eps), k tau_pk)          (eq. 19 + peak torque)
    power_conserving: cap = min(P / (|qd| + eps), k tau_pk)               (theta_dot_m = k qd)
    dc_motor:         cap = k tau_pk max(1 - k|qd| / w_max, 0)            (torque-speed line)
    static:           cap = k tau_pk                                     (baseline; dtau ignored)
    tau_j,safe = max(cap - k d, 0),  d = |dtau| ("abs") or dtau ("signed", paper literal).
Motor space (per leg, A = diag(k) J_m2j, b_j = tau_j,safe):
    abs:       b_m = |A^-1| b_j          (bounding box of the pre-image A^-1(box))
    inscribed: b_m[j] = min_{i: A_ij != 0} b_j[i] / sum_j' |A_ij'|   (A box(b_m) lies inside box(b_j))
    then b_m = min(b_m, motor peak torque).
"""

from __future__ import annotations

import numpy as np

from legged_tendon.kernels.transmission_ref import leg_stack


def joint_torque_bound(qd: np.ndarray, dtau: np.ndarray, k: np.ndarray, p_limit: np.ndarray,
                       peak: np.ndarray, w_max: np.ndarray, eps: np.ndarray | float, mode: str,
                       delta_sign: str = "abs") -> np.ndarray:
    """tau_j,safe for (N, D) qd and dtau; per-joint parameters broadcast (D,); eps scalar or (N,)."""
    qd = np.asarray(qd, dtype=np.float64)
    eps = np.asarray(eps, dtype=np.float64)
    eps = eps[:, None] if eps.ndim == 1 else eps
    aqd = np.abs(qd)
    cap = k * peak + 0.0 * aqd
    if mode == "paper":
        cap = np.minimum(p_limit * k**2 / (aqd + eps), cap)
    elif mode == "power_conserving":
        cap = np.minimum(p_limit / (aqd + eps), cap)
    elif mode == "dc_motor":
        cap = cap * np.maximum(1.0 - k * aqd / w_max, 0.0)
    elif mode != "static":
        raise ValueError(f"mode: unknown bound mode {mode!r}")
    d = np.abs(dtau) if delta_sign == "abs" else np.asarray(dtau, dtype=np.float64)
    if mode == "static":
        d = 0.0 * d
    return np.maximum(cap - k * d, 0.0)


def motor_torque_bound(b_j: np.ndarray, A: np.ndarray, peak_m: np.ndarray, mapping: str = "abs",
                       num_legs: int = 2) -> np.ndarray:
    """Motor-space bound (N, L*M) from the joint bound box b_j (N, L*M)."""
    mats = leg_stack(A, num_legs)
    n = b_j.shape[0]
    L, M, _ = mats.shape
    bj = np.asarray(b_j, dtype=np.float64).reshape(n, L, M)
    if mapping == "abs":
        bm = np.einsum("lji,nli->nlj", np.abs(np.linalg.inv(mats)), bj)
    elif mapping == "inscribed":
        rows = np.abs(mats).sum(axis=-1)  # (L, M)
        share = bj / rows[None]  # (N, L, M) per joint i
        mask = mats != 0.0  # (L, i, j)
        cand = np.where(mask[None], share[..., :, None], np.inf)  # (N, L, i, j)
        bm = cand.min(axis=2)
    else:
        raise ValueError(f"mapping: unknown box mapping {mapping!r}")
    peak = np.tile(np.asarray(peak_m, dtype=np.float64), L)
    return np.minimum(bm.reshape(n, L * M), peak)


def clip_torque(tau: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Clip tau into [-bound, bound] elementwise (N*m)."""
    return np.clip(tau, -bound, bound)


def soft_limit_penalty(tau: np.ndarray, bound: np.ndarray, soft: float) -> np.ndarray:
    """sum_i max(|tau_i| - soft * bound_i, 0) per env, N*m (paper eq. 31)."""
    return np.maximum(np.abs(tau) - soft * bound, 0.0).sum(axis=1)


def bound_metrics(tau_j: np.ndarray, qd: np.ndarray, tau_j_safe: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(over-the-bound flag |tau_j| > tau_j,safe, instantaneous joint power tau_j qd in W)."""
    return np.abs(tau_j) > tau_j_safe, tau_j * qd
