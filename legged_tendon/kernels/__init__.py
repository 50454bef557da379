"""Warp building blocks of the actuator chain, each beside its NumPy reference (``*_ref`` modules).

Public API:
    Transmission            motor <-> joint torques / positions / velocities (A = diag(k) J_m2j)
    ErrorModel              e1, e2, dtau_e, dtau (tendon elasticity + motor attenuation)
    joint_torque_bound      the interval (lo, hi) of tau_j,safe in modes paper / power_conserving / dc_motor / static
    motor_torque_bound      joint bound box [lo, hi] -> motor-space interval (abs or inscribed)
    clip_and_penalty        clip the motor command into its interval, soft-limit penalty per env
    bound_metrics           outside-the-bound flag and instantaneous joint power

The fused chain that uses them inside env.step is ``legged_tendon.actuator.warp_chain.WarpChain``.
"""

from legged_tendon.kernels.error_model import ErrorModel
from legged_tendon.kernels.torque_bound import bound_metrics, clip_and_penalty, joint_torque_bound, motor_torque_bound
from legged_tendon.kernels.transmission import Transmission

__all__ = ["ErrorModel", "Transmission", "bound_metrics", "clip_and_penalty", "joint_torque_bound", "motor_torque_bound"]
