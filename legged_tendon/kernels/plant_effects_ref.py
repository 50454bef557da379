"""NumPy reference of the simulator's hidden plant effects (``plant_effects``), float64.

The plant's effects are the workbench's effects (``legged_tendon.sysid.effects``) with the same
equations, so that a plant identified by the workbench can be put back into the simulator
(``legged_tendon.sysid.to_env``). Applied after the actuator chain, on its applied motor torques
tau_m = g clip(u) with g = strength (1 - lambda) the chain's per-env gain (N*m), per joint c:

    dead zone (motor side, on the clipped command, before the gain; the workbench's ``dead_zone``
    at its "motor" stage):
        tau_m' = g sign(clip(u)) max(|clip(u)| - delta_c, 0) = sign(tau_m) max(|tau_m| - g delta_c, 0)
    transmission:             tau_j' = A tau_m'
    joint friction (the workbench's ``coulomb_viscous``):
        tau_j'' = tau_j' - F_c tanh(qd / SIGN_VELOCITY) - b qd

``tanh(qd / SIGN_VELOCITY)`` is the regularised Coulomb sign: one constant for the simulator and the
workbench's friction-like effects (``sysid.effects.base`` imports it from here).
"""

from __future__ import annotations

import numpy as np

from legged_tendon.kernels.transmission_ref import motor_to_joint_torque

# Regularised sign of a velocity, tanh(v / SIGN_VELOCITY), rad/s: a pre-sliding regime of ~3 deg/s
# where a real joint does not switch its friction instantly and a velocity estimate's sign is
# unreliable; also a gentler velocity feedback (F_c / SIGN_VELOCITY) for the explicit joint_f.
SIGN_VELOCITY = 0.05


def dead_zone(tau_m: np.ndarray, deadband: np.ndarray, gain: np.ndarray | float = 1.0) -> np.ndarray:
    """Dead-zoned applied motor torque: sign(tau_m) max(|tau_m| - gain * deadband, 0), N*m."""
    return np.sign(tau_m) * np.maximum(np.abs(tau_m) - np.asarray(gain) * deadband, 0.0)


def plant_torque(tau_m: np.ndarray, qd: np.ndarray, A: np.ndarray, deadband: np.ndarray, coulomb: np.ndarray,
                 viscous: np.ndarray, num_legs: int = 2, gain: np.ndarray | float = 1.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(tau_m', tau_j'): the applied motor torques (N, D) after the dead zone and the joint torques
    (N, D) the plant applies, for chain motor torques ``tau_m`` (N, D), joint velocities ``qd``
    (rad/s) and the chain's gain strength * (1 - lambda) (N, D) or a scalar."""
    tm = dead_zone(tau_m, deadband, gain)
    tj = motor_to_joint_torque(tm, A, num_legs)
    return tm, tj - coulomb * np.tanh(qd / SIGN_VELOCITY) - viscous * qd
