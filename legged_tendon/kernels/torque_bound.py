"""Torque bound, motor-space mapping, clipping, soft-limit penalty and bound metrics (Warp).

Equations: see ``torque_bound_ref``. Every function accepts ``wp.array`` or ``torch.Tensor``
inputs of dtype float32 and optional preallocated outputs (then no allocation happens).
"""

from __future__ import annotations

from typing import Any

import warp as wp

from legged_tendon.actuator.modes import BOUND_MODE_IDS, MAPPING_IDS
from legged_tendon.kernels._arrays import as_warp, out_or_new
from legged_tendon.kernels.funcs import joint_bound, motor_bound
from legged_tendon.kernels.transmission import Transmission


@wp.kernel
def joint_bound_kernel(qd: wp.array2d(dtype=float), dtau: wp.array2d(dtype=float), k: wp.array(dtype=float),
                       p_limit: wp.array(dtype=float), peak: wp.array(dtype=float), w_max: wp.array(dtype=float),
                       eps: wp.array(dtype=float), mode: int, signed_delta: int, out: wp.array2d(dtype=float)):
    env, c = wp.tid()
    out[env, c] = joint_bound(qd[env, c], dtau[env, c], k[c], p_limit[c], peak[c], w_max[c], eps[env],
                              mode, signed_delta)


@wp.kernel
def motor_bound_kernel(b_j: wp.array2d(dtype=float), abs_a_inv: wp.array3d(dtype=float),
                       a: wp.array3d(dtype=float), row_abs_sum: wp.array2d(dtype=float),
                       peak_m: wp.array(dtype=float), M: int, mapping: int, out: wp.array2d(dtype=float)):
    env, leg = wp.tid()
    for j in range(M):
        out[env, leg * M + j] = motor_bound(b_j, env, leg, j, M, abs_a_inv, a, row_abs_sum,
                                            peak_m[leg * M + j], mapping)


@wp.kernel
def clip_penalty_kernel(tau: wp.array2d(dtype=float), bound: wp.array2d(dtype=float), soft: float, D: int,
                        clipped: wp.array2d(dtype=float), penalty: wp.array(dtype=float)):
    env = wp.tid()
    s = float(0.0)
    for c in range(D):
        t = tau[env, c]
        b = bound[env, c]
        clipped[env, c] = wp.clamp(t, -b, b)
        s += wp.max(wp.abs(t) - soft * b, 0.0)
    penalty[env] = s


@wp.kernel
def metrics_kernel(tau_j: wp.array2d(dtype=float), qd: wp.array2d(dtype=float), safe: wp.array2d(dtype=float),
                   over: wp.array2d(dtype=float), power: wp.array2d(dtype=float)):
    env, c = wp.tid()
    t = tau_j[env, c]
    over[env, c] = wp.where(wp.abs(t) > safe[env, c], 1.0, 0.0)
    power[env, c] = t * qd[env, c]


def _per_joint(x: Any, name: str, d: int, device: Any) -> wp.array:
    return as_warp(x, name, (d,), device=device)


def joint_torque_bound(qd: Any, dtau: Any, k: Any, p_limit: Any, peak: Any, w_max: Any, eps: Any,
                       mode: str = "paper", delta_sign: str = "abs", out: Any = None) -> wp.array:
    """tau_j,safe (N, D) in N*m. Per-joint params are (D,) arrays; ``eps`` is (N,) in rad/s."""
    if mode not in BOUND_MODE_IDS:
        raise ValueError(f"mode: expected one of {sorted(BOUND_MODE_IDS)}, got {mode!r}")
    if delta_sign not in ("abs", "signed"):
        raise ValueError(f"delta_sign: expected 'abs' or 'signed', got {delta_sign!r}")
    q = as_warp(qd, "qd", (None, None))
    dev = q.device
    n, d = q.shape
    args = [as_warp(dtau, "dtau", (n, d), device=dev)]
    args += [_per_joint(x, nm, d, dev) for x, nm in ((k, "k"), (p_limit, "p_limit"), (peak, "peak"), (w_max, "w_max"))]
    args.append(as_warp(eps, "eps", (n,), device=dev))
    res = out_or_new(out, "out", (n, d), dev)
    wp.launch(joint_bound_kernel, dim=(n, d), inputs=[q, *args, BOUND_MODE_IDS[mode], int(delta_sign == "signed")],
              outputs=[res], device=dev)
    return res


def motor_torque_bound(b_j: Any, transmission: Transmission, peak_m: Any, mapping: str = "abs",
                       out: Any = None) -> wp.array:
    """Motor-space bound (N, L*M), N*m, from the joint bound box; ``peak_m`` is (L*M,) motor peaks."""
    if mapping not in MAPPING_IDS:
        raise ValueError(f"mapping: expected one of {sorted(MAPPING_IDS)}, got {mapping!r}")
    tr = transmission
    bj = as_warp(b_j, "b_j", (None, tr.dofs), device=tr.device)
    n = bj.shape[0]
    pk = _per_joint(peak_m, "peak_m", tr.dofs, tr.device)
    res = out_or_new(out, "out", (n, tr.dofs), tr.device)
    wp.launch(motor_bound_kernel, dim=(n, tr.num_legs),
              inputs=[bj, tr.abs_A_inv, tr.A, tr.row_abs_sum, pk, tr.M, MAPPING_IDS[mapping]], outputs=[res],
              device=tr.device)
    return res


def clip_and_penalty(tau: Any, bound: Any, soft: float = 0.95, clipped: Any = None,
                     penalty: Any = None) -> tuple[wp.array, wp.array]:
    """Clip tau into [-bound, bound] and return (clipped (N, D), penalty (N,)) with
    penalty = sum_i max(|tau_i| - soft bound_i, 0) evaluated on the unclipped tau (N*m)."""
    if not 0.0 < soft <= 1.0:
        raise ValueError(f"soft: must be in (0, 1], got {soft}")
    t = as_warp(tau, "tau", (None, None))
    n, d = t.shape
    b = as_warp(bound, "bound", (n, d), device=t.device)
    c = out_or_new(clipped, "clipped", (n, d), t.device)
    p = out_or_new(penalty, "penalty", (n,), t.device)
    wp.launch(clip_penalty_kernel, dim=n, inputs=[t, b, float(soft), d], outputs=[c, p], device=t.device)
    return c, p


def bound_metrics(tau_j: Any, qd: Any, tau_j_safe: Any, over: Any = None, power: Any = None) -> tuple[wp.array, wp.array]:
    """(over-the-bound flag as 0/1 float, instantaneous joint power tau_j*qd in W), both (N, D)."""
    t = as_warp(tau_j, "tau_j", (None, None))
    n, d = t.shape
    q = as_warp(qd, "qd", (n, d), device=t.device)
    s = as_warp(tau_j_safe, "tau_j_safe", (n, d), device=t.device)
    o = out_or_new(over, "over", (n, d), t.device)
    pw = out_or_new(power, "power", (n, d), t.device)
    wp.launch(metrics_kernel, dim=(n, d), inputs=[t, q, s], outputs=[o, pw], device=t.device)
    return o, pw
