"""Tendon-elasticity and motor-error terms as a Warp kernel (see ``error_model_ref`` for equations)."""

from __future__ import annotations

from typing import Any

import warp as wp

from legged_tendon.kernels._arrays import as_warp, out_or_new
from legged_tendon.kernels.leg import leg_funcs
from legged_tendon.kernels.transmission import Transmission


_KERNELS: dict[int, Any] = {}


def error_terms_kernel(M: int) -> Any:
    """The error-model kernel for M joints per leg (cached): one thread per (env, leg), ``leg.error_leg``."""
    if M not in _KERNELS:
        lf = leg_funcs(M)

        @wp.kernel(enable_backward=False, module="unique")
        def kernel(a_invT: wp.array3d(dtype=float), m_c: wp.array2d(dtype=float), m_t: wp.array2d(dtype=float),
                   j_c: wp.array2d(dtype=float), tau_m: wp.array2d(dtype=float), lam: wp.array2d(dtype=float),
                   K: wp.array(dtype=float), r_m: wp.array(dtype=float), stage: wp.array(dtype=int),
                   upstream: wp.array(dtype=int), e1: wp.array2d(dtype=float), e2: wp.array2d(dtype=float),
                   dtau_e: wp.array2d(dtype=float), dtau: wp.array2d(dtype=float)):
            env, leg = wp.tid()
            b = leg * wp.static(M)
            lf.error_leg(env, leg, a_invT, lf.get(m_c, env, b), lf.get(m_t, env, b), lf.get(j_c, env, b),
                         lf.get(tau_m, env, b), lam, K[env], r_m, stage, upstream, e1, e2, dtau_e, dtau)

        _KERNELS[M] = kernel
    return _KERNELS[M]


class ErrorModel:
    """Device-side error model of one robot.

    Args:
        transmission: the robot's ``Transmission`` (gives A^-T and the device).
        r_m: motor pulley radius per joint of one leg, m.
        stage: tendon stage per joint (0 direct, 1 single, 2 cascaded).
        upstream: upstream joint of each cascaded joint (-1 otherwise).
    """

    def __init__(self, transmission: Transmission, r_m: Any, stage: Any, upstream: Any):
        self.tr = transmission
        dev = transmission.device
        self.r_m = wp.array([float(x) for x in r_m], dtype=float, device=dev)
        self.stage = wp.array([int(x) for x in stage], dtype=int, device=dev)
        self.upstream = wp.array([int(x) for x in upstream], dtype=int, device=dev)
        if len(r_m) != transmission.M:
            raise ValueError(f"r_m: expected {transmission.M} entries (joints per leg), got {len(r_m)}")

    def __call__(self, m_c: Any, m_t: Any, j_c: Any, tau_m: Any, lam: Any, K: Any,
                 out: dict[str, Any] | None = None) -> dict[str, wp.array]:
        """Compute e1, e2 (rad), dtau_e and dtau (N*m) for (N, L*M) inputs.

        ``lam`` is (N, L*M); ``K`` is (N,) in N/m. ``out`` may hold preallocated arrays under the
        keys e1, e2, dtau_e, dtau (allocation-free call).
        """
        tr = self.tr
        dev, d = tr.device, tr.dofs
        jc = as_warp(j_c, "j_c", (None, d), device=dev)
        n = jc.shape[0]
        ins = [as_warp(x, nm, (n, d), device=dev) for x, nm in ((m_c, "m_c"), (m_t, "m_t"), (tau_m, "tau_m"),
                                                                 (lam, "lam"))]
        Ka = as_warp(K, "K", (n,), device=dev)
        out = out or {}
        res = {k: out_or_new(out.get(k), k, (n, d), dev) for k in ("e1", "e2", "dtau_e", "dtau")}
        wp.launch(error_terms_kernel(tr.M), dim=(n, tr.num_legs),
                  inputs=[tr.A_invT, ins[0], ins[1], jc, ins[2], ins[3], Ka, self.r_m, self.stage,
                          self.upstream],
                  outputs=[res["e1"], res["e2"], res["dtau_e"], res["dtau"]], device=dev)
        return res
