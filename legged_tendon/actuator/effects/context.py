"""What an effect's Warp stage sees: the chain context struct and shared Warp helpers.

One thread of the chain kernel handles one (env, leg). An effect's stage function is called with the
context ``c``, the env, the leg, its column (``col``, in the leg) and its slot (its row in ``c.theta``
and ``c.state``); it updates the signal of its stage in place:

    command, motor   c.u[env, col]           motor command (N*m, motor side), before / after the clip; for a
                                             motor effect the current does not carry (current_sensed = False)
                                             the torque from the current, s (1 - lambda) u, in its place
    transmission     c.tau_j[env, col]       joint torque right after tau_j = A tau_m (N*m)
    joint            c.tau_j[env, col]       joint torque at the joint (friction)
    sensor           c.tau_j_meas[env, col]  joint-torque sensor reading (N*m)
    encoder          c.enc[env, col]         motor-encoder error theta_m - A^T q (rad, motor side), or
                     c.q_meas[env, col]      the joint-encoder reading (the kernel then reports the
                                             measured error theta_m - A^T q_meas)

Shapes: (N, D) per-column signals (D = L * M, leg-major), theta (N, S, P), state (N, S, H).
"""

from __future__ import annotations

import warp as wp

from legged_tendon.actuator.modes import SIGN_VELOCITY

_SIGN_VELOCITY = wp.constant(float(SIGN_VELOCITY))


@wp.struct
class ChainCtx:
    q: wp.array2d(dtype=float)           # joint position (the physics'), rad
    q_meas: wp.array2d(dtype=float)      # joint-encoder reading, rad (= q unless a joint-sensor effect acts)
    qd: wp.array2d(dtype=float)          # joint velocity, rad/s
    w_m: wp.array2d(dtype=float)         # motor velocity A^T qd, rad/s
    u: wp.array2d(dtype=float)           # motor command being shaped, N*m
    tau_m: wp.array2d(dtype=float)       # applied motor torque of this step, N*m
    tau_m_meas: wp.array2d(dtype=float)  # the motor torque the current sensor sees (before the shaft effects), N*m
    tau_prev: wp.array2d(dtype=float)    # applied motor torque of the previous step, N*m
    tau_j: wp.array2d(dtype=float)       # joint torque, N*m
    tau_j_meas: wp.array2d(dtype=float)  # joint-torque sensor reading, N*m
    enc: wp.array2d(dtype=float)         # motor-encoder error, rad
    theta: wp.array3d(dtype=float)       # effect parameters (N, S, P)
    state: wp.array3d(dtype=float)       # effect state (N, S, H)
    A: wp.array3d(dtype=float)           # torque map per leg (L, M, M)
    k: wp.array(dtype=float)             # joint/motor ratio per column
    r_m: wp.array(dtype=float)           # motor pulley radius per column, m
    peak_m: wp.array(dtype=float)        # motor peak torque per column, N*m
    coupled: wp.array(dtype=int)         # per-leg indices of the coupled joints
    K0: float                            # nominal tendon stiffness, N/m
    dt: float                            # chain step, s
    M: int                               # joints per leg


@wp.func
def wp_smooth_sign(v: float) -> float:
    """tanh(v / SIGN_VELOCITY): the regularised sign of the friction-like effects (NumPy: smooth_sign)."""
    return wp.tanh(v / _SIGN_VELOCITY)
