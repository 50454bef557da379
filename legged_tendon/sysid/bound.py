"""The controller's torque bound recomputed from logged states with the kernels' NumPy references.

The robot's controller clips the commanded motor torque into ``tau_m_bound`` computed from what it
measured at that tick (joint velocity, motor and joint encoders for the tendon error, the last applied
motor torque for the motor-error term). The workbench recomputes the same bound from the logged
channels so that the replay clips exactly as the controller did.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.kernels import error_model_ref as er
from legged_tendon.kernels import torque_bound_ref as tb


def controller_bound(params: ActuatorParams, q: np.ndarray, qd: np.ndarray, m_pos: np.ndarray,
                     tau_prev: np.ndarray, clip_mode: str | None = None) -> dict[str, np.ndarray]:
    """Joint-space safe bound and motor-space clip bound for (T, D) logged states.

    Args:
        params: actuator parameters (bound mode, limits, error model).
        q, qd: joint position (rad) and velocity (rad/s) as the controller measured them.
        m_pos: motor positions (rad, motor side) as measured.
        tau_prev: the previously applied motor torque (N*m) as the controller knew it.
        clip_mode: bound mode used for clipping (default: the robot's ``bound.mode``).

    Returns:
        ``{"tau_j_safe", "b_j_clip", "tau_m_bound", "dtau"}``, each (T, D).
    """
    M = params.joints_per_leg
    D = q.shape[1]
    L = D // M
    A = params.torque_map()
    tile = lambda x: np.tile(np.asarray(x, dtype=np.float64), L)
    err = er.error_terms(m_pos, m_pos, q, tau_prev, tile(params.lam), params.K, params.r_m, params.tendon_stage,
                         params.upstream, A, L)
    args = (tile(params.k), tile(params.power_limit), tile(params.peak_torque), tile(params.max_speed),
            params.epsilon)
    safe = tb.joint_torque_bound(qd, err["dtau"], *args, params.bound_mode, params.delta_sign)
    mode = clip_mode or params.bound_mode
    b_j = safe if mode == params.bound_mode else tb.joint_torque_bound(qd, err["dtau"], *args, mode, params.delta_sign)
    b_m = tb.motor_torque_bound(b_j, A, params.peak_torque, params.box_mapping, L)
    return {"tau_j_safe": safe, "b_j_clip": b_j, "tau_m_bound": b_m, "dtau": err["dtau"]}
