"""Torque bound, motor-space mapping, clipping, soft-limit penalty and bound metrics (Warp).

Equations: see ``torque_bound_ref``. Every bound is an interval [lo, hi] (N*m); the symmetric modes
give lo = -hi, and every function taking a bound takes its upper end as before and the lower end as
an optional keyword (default: -upper). Every function accepts ``wp.array`` or ``torch.Tensor`` inputs
of dtype float32 and optional preallocated outputs (then no allocation happens).

Non-finite inputs are neutralised on the device (``funcs``; docs/model.md §6); ``joint_torque_bound``
rejects eps <= 0 (or non-finite) on the host: a ValueError naming ``eps``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from legged_tendon.actuator.modes import BOUND_MODE_IDS, MAPPING_IDS
from legged_tendon.kernels._arrays import as_warp, out_or_new
from legged_tendon.kernels.funcs import clip_command, joint_bound, lower_end, ordered, soft_excess
from legged_tendon.kernels.leg import leg_funcs
from legged_tendon.kernels.transmission import Transmission

wp.set_module_options({"enable_backward": False})  # no gradients are taken through these kernels


@wp.kernel
def joint_bound_kernel(qd: wp.array2d(dtype=float), dtau: wp.array2d(dtype=float), k: wp.array(dtype=float),
                       p_limit: wp.array(dtype=float), peak: wp.array(dtype=float), w_max: wp.array(dtype=float),
                       eps: wp.array(dtype=float), mode: int, signed_delta: int, out_lo: wp.array2d(dtype=float),
                       out: wp.array2d(dtype=float)):
    env, c = wp.tid()
    lo, hi = joint_bound(qd[env, c], dtau[env, c], k[c], p_limit[c], peak[c], w_max[c], eps[env], mode, signed_delta)
    out_lo[env, c] = lo
    out[env, c] = hi


_MOTOR_KERNELS: dict[int, Any] = {}


def motor_bound_kernel(M: int) -> Any:
    """The motor-space interval kernel for M joints per leg (cached): one thread per (env, leg),
    ``leg.motor_box`` on the joint box with non-finite ends taken as 0 and an inverted one collapsed."""
    if M not in _MOTOR_KERNELS:
        lf = leg_funcs(M)

        @wp.kernel(enable_backward=False, module="unique")
        def kernel(b_j_lo: wp.array2d(dtype=float), b_j: wp.array2d(dtype=float), symmetric: int,
                   a_inv: wp.array3d(dtype=float), a: wp.array3d(dtype=float), row_abs_sum: wp.array2d(dtype=float),
                   peak_m: wp.array(dtype=float), mapping: int, out_lo: wp.array2d(dtype=float),
                   out: wp.array2d(dtype=float)):
            env, leg = wp.tid()
            base = leg * wp.static(M)
            lo_j = lf.vec()
            hi_j = lf.vec()
            for i in range(wp.static(M)):
                lo, hi = ordered(lower_end(b_j_lo, b_j, env, base + i, symmetric), b_j[env, base + i])
                lo_j[i] = lo
                hi_j[i] = hi
            for j in range(wp.static(M)):
                lo, hi = lf.motor_box(lo_j, hi_j, leg, j, a_inv, a, row_abs_sum, peak_m[base + j], mapping)
                out_lo[env, base + j] = lo
                out[env, base + j] = hi

        _MOTOR_KERNELS[M] = kernel
    return _MOTOR_KERNELS[M]


@wp.kernel
def clip_penalty_kernel(tau: wp.array2d(dtype=float), bound: wp.array2d(dtype=float),
                        bound_lo: wp.array2d(dtype=float), symmetric: int, soft: float, D: int,
                        clipped: wp.array2d(dtype=float), penalty: wp.array(dtype=float)):
    env = wp.tid()
    s = float(0.0)
    for c in range(D):
        lo, hi = ordered(lower_end(bound_lo, bound, env, c, symmetric), bound[env, c])
        t = tau[env, c]
        clipped[env, c] = clip_command(t, lo, hi)
        s += soft_excess(t, lo, hi, soft)
    penalty[env] = s


@wp.kernel
def metrics_kernel(tau_j: wp.array2d(dtype=float), qd: wp.array2d(dtype=float), safe: wp.array2d(dtype=float),
                   safe_lo: wp.array2d(dtype=float), symmetric: int, over: wp.array2d(dtype=float),
                   power: wp.array2d(dtype=float)):
    env, c = wp.tid()
    t = tau_j[env, c]
    hi = safe[env, c]
    lo = lower_end(safe_lo, safe, env, c, symmetric)
    bad = not (wp.isfinite(t) and wp.isfinite(hi) and wp.isfinite(lo))
    over[env, c] = wp.where(bad or t > hi or t < lo, 1.0, 0.0)
    power[env, c] = t * qd[env, c]


def _per_joint(x: Any, name: str, d: int, device: Any) -> wp.array:
    return as_warp(x, name, (d,), device=device)


def _check_eps(eps: wp.array) -> None:
    """eps must be finite and > 0 rad/s (read on the host; skipped while a CUDA graph is captured, where the
    device function's guard gives a bound of 0 instead)."""
    dev = eps.device
    if dev.is_cuda and dev.is_capturing:
        return
    e = eps.numpy()
    bad = ~(np.isfinite(e) & (e > 0.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"eps: expected finite values > 0 rad/s, got {float(e[i])} at env {i}")


def joint_torque_bound(qd: Any, dtau: Any, k: Any, p_limit: Any, peak: Any, w_max: Any, eps: Any,
                       mode: str = "paper", delta_sign: str = "abs", out: Any = None,
                       out_lo: Any = None) -> tuple[wp.array, wp.array]:
    """The safe joint-torque interval (lo, hi), each (N, D) in N*m (``out``: the upper end, ``out_lo``: the
    lower end). Per-joint params are (D,) arrays; ``eps`` is (N,) in rad/s, finite and > 0 (else ValueError)."""
    if mode not in BOUND_MODE_IDS:
        raise ValueError(f"mode: expected one of {sorted(BOUND_MODE_IDS)}, got {mode!r}")
    if delta_sign not in ("abs", "signed"):
        raise ValueError(f"delta_sign: expected 'abs' or 'signed', got {delta_sign!r}")
    q = as_warp(qd, "qd", (None, None))
    dev = q.device
    n, d = q.shape
    args = [as_warp(dtau, "dtau", (n, d), device=dev)]
    args += [_per_joint(x, nm, d, dev) for x, nm in ((k, "k"), (p_limit, "p_limit"), (peak, "peak"), (w_max, "w_max"))]
    e = as_warp(eps, "eps", (n,), device=dev)
    _check_eps(e)
    args.append(e)
    res = out_or_new(out, "out", (n, d), dev)
    res_lo = out_or_new(out_lo, "out_lo", (n, d), dev)
    wp.launch(joint_bound_kernel, dim=(n, d), inputs=[q, *args, BOUND_MODE_IDS[mode], int(delta_sign == "signed")],
              outputs=[res_lo, res], device=dev)
    return res_lo, res


def motor_torque_bound(b_j: Any, transmission: Transmission, peak_m: Any, mapping: str = "abs",
                       out: Any = None, *, b_j_lo: Any = None, out_lo: Any = None) -> tuple[wp.array, wp.array]:
    """Motor-space interval (lo, hi), each (N, L*M) in N*m, from the joint box [b_j_lo, b_j] (``b_j_lo``
    None: -b_j); ``peak_m`` is (L*M,) motor peaks. ``out`` / ``out_lo``: the upper / lower end."""
    if mapping not in MAPPING_IDS:
        raise ValueError(f"mapping: expected one of {sorted(MAPPING_IDS)}, got {mapping!r}")
    tr = transmission
    bj = as_warp(b_j, "b_j", (None, tr.dofs), device=tr.device)
    n = bj.shape[0]
    pk = _per_joint(peak_m, "peak_m", tr.dofs, tr.device)
    res = out_or_new(out, "out", (n, tr.dofs), tr.device)
    res_lo = out_or_new(out_lo, "out_lo", (n, tr.dofs), tr.device)
    lo_in = bj if b_j_lo is None else as_warp(b_j_lo, "b_j_lo", (n, tr.dofs), device=tr.device)
    wp.launch(motor_bound_kernel(tr.M), dim=(n, tr.num_legs),
              inputs=[lo_in, bj, int(b_j_lo is None), tr.A_inv, tr.A, tr.row_abs_sum, pk, MAPPING_IDS[mapping]],
              outputs=[res_lo, res], device=tr.device)
    return res_lo, res


def clip_and_penalty(tau: Any, bound: Any, soft: float = 0.95, clipped: Any = None, penalty: Any = None, *,
                     bound_lo: Any = None) -> tuple[wp.array, wp.array]:
    """Clip tau into [bound_lo, bound] (``bound_lo`` None: -bound) and return (clipped (N, D), penalty (N,))
    with penalty = sum_i of the distance of tau_i outside centre_i +- soft * half-width_i, evaluated on the
    unclipped tau (N*m); for a symmetric bound that is sum_i max(|tau_i| - soft bound_i, 0). A non-finite
    tau_i clips as 0 and costs the width bound_i - bound_lo_i."""
    if not 0.0 < soft <= 1.0:
        raise ValueError(f"soft: must be in (0, 1], got {soft}")
    t = as_warp(tau, "tau", (None, None))
    n, d = t.shape
    b = as_warp(bound, "bound", (n, d), device=t.device)
    bl = b if bound_lo is None else as_warp(bound_lo, "bound_lo", (n, d), device=t.device)
    c = out_or_new(clipped, "clipped", (n, d), t.device)
    p = out_or_new(penalty, "penalty", (n,), t.device)
    wp.launch(clip_penalty_kernel, dim=n, inputs=[t, b, bl, int(bound_lo is None), float(soft), d], outputs=[c, p],
              device=t.device)
    return c, p


def bound_metrics(tau_j: Any, qd: Any, tau_j_safe: Any, over: Any = None, power: Any = None, *,
                  tau_j_safe_lo: Any = None) -> tuple[wp.array, wp.array]:
    """(over-the-bound flag as 0/1 float: tau_j outside [tau_j_safe_lo, tau_j_safe] (lo None: -tau_j_safe), or
    any of them non-finite; instantaneous joint power tau_j*qd in W), both (N, D)."""
    t = as_warp(tau_j, "tau_j", (None, None))
    n, d = t.shape
    q = as_warp(qd, "qd", (n, d), device=t.device)
    s = as_warp(tau_j_safe, "tau_j_safe", (n, d), device=t.device)
    sl = s if tau_j_safe_lo is None else as_warp(tau_j_safe_lo, "tau_j_safe_lo", (n, d), device=t.device)
    o = out_or_new(over, "over", (n, d), t.device)
    pw = out_or_new(power, "power", (n, d), t.device)
    wp.launch(metrics_kernel, dim=(n, d), inputs=[t, q, s, sl, int(tau_j_safe_lo is None)], outputs=[o, pw],
              device=t.device)
    return o, pw
