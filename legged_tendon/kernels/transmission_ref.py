"""NumPy reference of the tendon transmission (motor <-> joint maps), float64.

Convention: tau_j = A tau_m with A = diag(k) J_m2j (per leg). Positions and velocities map with the
power-conjugate: theta_m = A^T q_j, so that tau_m . theta_dot_m = tau_j . q_dot_j. With A diagonal
this is the paper's theta_m = k q_j (e_knee1 = m_kc/3 - j_kc). Arrays are (N, L*M): N envs, L legs,
M joints per leg; ``A`` is (M, M) (same for every leg) or (L, M, M).
"""

from __future__ import annotations

import numpy as np

MAX_CONDITION = 1.0e6


def check_invertible(A: np.ndarray, name: str = "transmission matrix", max_cond: float = MAX_CONDITION) -> None:
    """Raise ValueError if ``A`` (square, or a stack of squares) is singular or ill-conditioned."""
    A = np.asarray(A, dtype=np.float64)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise ValueError(f"{name}: must be square, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name}: contains NaN or inf")
    for mat in A.reshape(-1, A.shape[-1], A.shape[-1]):
        cond = np.linalg.cond(mat)
        if not np.isfinite(cond) or cond > max_cond:
            raise ValueError(f"{name}: singular or ill-conditioned (condition number {cond:.3g} > {max_cond:.0e}); "
                             "a lost minus sign in J_m2j makes it singular")


def leg_stack(A: np.ndarray, num_legs: int) -> np.ndarray:
    """Return A as an (L, M, M) stack."""
    A = np.asarray(A, dtype=np.float64)
    return np.broadcast_to(A, (num_legs,) + A.shape[-2:]) if A.ndim == 2 else A


def leg_apply(mats: np.ndarray, x: np.ndarray) -> np.ndarray:
    """y[:, leg] = mats[leg] @ x[:, leg] for x of shape (N, L*M)."""
    n = x.shape[0]
    L, M, _ = mats.shape
    xl = np.asarray(x, dtype=np.float64).reshape(n, L, M)
    return np.einsum("lij,nlj->nli", mats, xl).reshape(n, L * M)


def motor_to_joint_torque(tau_m: np.ndarray, A: np.ndarray, num_legs: int = 2) -> np.ndarray:
    """tau_j = A tau_m (N*m)."""
    return leg_apply(leg_stack(A, num_legs), tau_m)


def joint_to_motor_torque(tau_j: np.ndarray, A: np.ndarray, num_legs: int = 2) -> np.ndarray:
    """tau_m = A^-1 tau_j (N*m)."""
    return leg_apply(np.linalg.inv(leg_stack(A, num_legs)), tau_j)


def joint_to_motor_pos(q: np.ndarray, A: np.ndarray, num_legs: int = 2) -> np.ndarray:
    """theta_m = A^T q (rad, or rad/s for velocities)."""
    return leg_apply(np.swapaxes(leg_stack(A, num_legs), -1, -2), q)


def motor_to_joint_pos(theta: np.ndarray, A: np.ndarray, num_legs: int = 2) -> np.ndarray:
    """q = A^-T theta_m (rad, or rad/s for velocities)."""
    return leg_apply(np.swapaxes(np.linalg.inv(leg_stack(A, num_legs)), -1, -2), theta)
