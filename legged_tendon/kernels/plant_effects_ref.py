"""NumPy reference of the simulator's hidden plant effects (``plant_effects``), float64.

Applied after the actuator chain, on its applied motor torques tau_m (N*m), per joint c:
    dead zone (motor side):   tau_m' = sign(tau_m) max(|tau_m| - delta_c, 0)
    transmission:             tau_j' = A tau_m'
    joint friction:           tau_j'' = tau_j' - F_c tanh(qd / v_s) - b qd
``tanh(qd / v_s)`` (v_s = 0.02 rad/s) is the smooth Coulomb sign a time-stepping simulator needs.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.kernels.transmission_ref import motor_to_joint_torque

COULOMB_VS = 0.02  # rad/s


def plant_torque(tau_m: np.ndarray, qd: np.ndarray, A: np.ndarray, deadband: np.ndarray, coulomb: np.ndarray,
                 viscous: np.ndarray, num_legs: int = 2) -> np.ndarray:
    """Joint torques (N, D) the plant applies for chain motor torques ``tau_m`` (N, D)."""
    tm = np.sign(tau_m) * np.maximum(np.abs(tau_m) - deadband, 0.0)
    tj = motor_to_joint_torque(tm, A, num_legs)
    return tj - coulomb * np.tanh(qd / COULOMB_VS) - viscous * qd
