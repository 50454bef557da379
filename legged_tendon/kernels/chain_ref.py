"""NumPy reference of the fused actuator chain (``chain.actuator_chain_kernel``), float64.

Composed from the single-stage references so that the fused kernel is checked against the same
equations the stage kernels are checked against.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.kernels import error_model_ref as er
from legged_tendon.kernels import torque_bound_ref as tb
from legged_tendon.kernels import transmission_ref as tr


def actuator_chain_ref(chain, q: np.ndarray, qd: np.ndarray, actions: np.ndarray, tau_prev: np.ndarray,
                       m_meas: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Evaluate the chain of an ``ActuatorChain`` (its parameters read back from the device)."""
    L = chain.num_legs
    A = chain.transmission.A_np
    g = lambda a: a.numpy().astype(np.float64)
    scale, qdef, kp, kd = g(chain.action_scale), g(chain.q_default), g(chain.kp), g(chain.kd)
    K, lam, eps, strength, comp = g(chain.K), g(chain.lam), g(chain.eps), g(chain.strength), g(chain.compliance)
    inv_modes = {v: k for k, v in tb.BOUND_MODE_IDS.items()}
    inv_maps = {v: k for k, v in tb.MAPPING_IDS.items()}
    m_vel = tr.joint_to_motor_pos(qd, A, L)
    m_pos = m_meas if m_meas is not None else tr.joint_to_motor_pos(q, A, L) + comp * tau_prev
    q_target = qdef + actions * scale
    if chain.cfg.control_type == "P":
        m_target = tr.joint_to_motor_pos(q_target, A, L)
        tau_pd = kp * (q_target - tr.motor_to_joint_pos(m_pos, A, L)) - kd * tr.motor_to_joint_pos(m_vel, A, L)
        tau_cmd = tr.joint_to_motor_torque(tau_pd, A, L)
    else:
        m_target = m_pos.copy()
        tau_pd = np.zeros_like(q)
        tau_cmd = actions * scale
    err = er.error_terms(m_pos, m_target, q, tau_prev, lam, K, g(chain.r_m), chain.stage.numpy(),
                         chain.upstream.numpy(), A, L)
    sign = "signed" if chain.signed else "abs"
    args = (g(chain.k), g(chain.p_limit), g(chain.peak), g(chain.w_max), eps)
    tau_j_safe = tb.joint_torque_bound(qd, err["dtau"], *args, inv_modes[chain.safe_mode], sign)
    b_j_clip = tb.joint_torque_bound(qd, err["dtau"], *args, inv_modes[chain.clip_mode], sign)
    peak_m = g(chain.peak_m)[: chain.M]
    tau_m_bound = tb.motor_torque_bound(b_j_clip, A, peak_m, inv_maps[chain.mapping], L)
    pen = np.maximum(np.abs(tau_cmd) - chain.soft * tau_m_bound, 0.0).reshape(-1, L, chain.M).sum(-1)
    att = 1.0 - lam if chain.apply_err else 1.0
    tau_m = tb.clip_torque(tau_cmd, tau_m_bound) * strength * att
    tau_j = tr.motor_to_joint_torque(tau_m, A, L)
    return {"q_target": q_target, "tau_pd": tau_pd, "m_pos": m_pos, "m_vel": m_vel, "m_target": m_target, "e1": err["e1"],
            "e2": err["e2"], "dtau_e": err["dtau_e"], "dtau": err["dtau"], "tau_cmd": tau_cmd,
            "tau_j_safe": tau_j_safe, "b_j_clip": b_j_clip, "tau_m_bound": tau_m_bound, "tau_m": tau_m,
            "tau_j": tau_j, "penalty": pen}
