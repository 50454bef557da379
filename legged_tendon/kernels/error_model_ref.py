"""NumPy reference of the tendon/motor error model (paper Sec. 2.2.2-2.3), float64.

Per joint i (joint-side angles; q_hat = A^-T theta_m is the joint angle the motor encoders imply,
which is m/k for an uncoupled joint, the paper's m_kc/3 and m_ac/2):
    stage 0 (direct drive):  e1 = 0,                           dtau_e = 0
    stage 1 (single tendon): e1 = q_hat_c - j_c,               dtau_e = K e1 r_m^2
    stage 2 (cascaded on u): e1 = q_hat_c - j_c + e1[u],       dtau_e = K (e1[u] r_m[u]^2 + e1 r_m^2)
    e2 = q_hat_t - q_hat_c            (motor tracking error mapped to the joint, rad)
    dtau_m = lambda tau_m             (motor attenuation, N*m)
    dtau = dtau_e + dtau_m            (N*m, motor side)
"""

from __future__ import annotations

import numpy as np

from legged_tendon.kernels.transmission_ref import motor_to_joint_pos


def error_terms(m_c: np.ndarray, m_t: np.ndarray, j_c: np.ndarray, tau_m: np.ndarray, lam: np.ndarray,
                K: np.ndarray | float, r_m: np.ndarray, stage: np.ndarray, upstream: np.ndarray,
                A: np.ndarray, num_legs: int = 2) -> dict[str, np.ndarray]:
    """Error terms for (N, L*M) batches. ``lam`` is (N, L*M) or (L*M,); ``K`` is scalar or (N,) in N/m;
    ``r_m``, ``stage``, ``upstream`` are per joint of one leg (M,)."""
    n, d = j_c.shape
    M = d // num_legs
    qc = motor_to_joint_pos(m_c, A, num_legs)
    qt = motor_to_joint_pos(m_t, A, num_legs)
    Kn = np.broadcast_to(np.asarray(K, dtype=np.float64), (n,))[:, None]
    e1 = np.zeros((n, d))
    de = np.zeros((n, d))
    for leg in range(num_legs):
        for i in range(M):  # upstream joints come first in every leg (validated by ActuatorParams)
            c = leg * M + i
            if stage[i] == 0:
                continue
            e1[:, c] = qc[:, c] - j_c[:, c]
            de[:, c] = Kn[:, 0] * e1[:, c] * r_m[i] ** 2
            if stage[i] == 2:
                u = leg * M + int(upstream[i])
                e1[:, c] += e1[:, u]
                de[:, c] = Kn[:, 0] * (e1[:, u] * r_m[int(upstream[i])] ** 2 + e1[:, c] * r_m[i] ** 2)
    e2 = qt - qc
    dm = np.broadcast_to(np.asarray(lam, dtype=np.float64), (n, d)) * tau_m
    return {"e1": e1, "e2": e2, "dtau_e": de, "dtau_m": dm, "dtau": de + dm}
