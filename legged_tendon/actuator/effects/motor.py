"""Motor effects (stage "motor", motor columns): cogging torque and thermal derating."""

from __future__ import annotations

import numpy as np
import warp as wp
from scipy.signal import lfilter

from legged_tendon.actuator.effects.base import Effect, Param
from legged_tendon.actuator.effects.context import ChainCtx


def motor_angle(inputs, joint: int) -> np.ndarray:
    """Rigid motor angle (A^T q)[joint] of every sample, rad (T,)."""
    leg, i = inputs.leg_of(joint)
    base = leg * inputs.M
    return inputs.q[:, base: base + inputs.M] @ inputs.A[:, i]


@wp.func
def cogging_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    i = col - leg * c.M
    th = float(0.0)
    for j in range(c.M):
        th += c.A[leg, j, i] * c.q[env, leg * c.M + j]
    n = wp.round(c.theta[env, slot, 2])
    c.u[env, col] = c.u[env, col] + c.theta[env, slot, 0] * wp.sin(n * th) + c.theta[env, slot, 1] * wp.cos(n * th)


@wp.func
def thermal_derating_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    """u' = u (1 - alpha H), H the low-pass of u^2 (time constant T_th); state: [H]."""
    x = c.u[env, col]
    T = c.theta[env, slot, 1]
    a = T / (T + c.dt)
    h = a * c.state[env, slot, 0] + (1.0 - a) * x * x
    c.state[env, slot, 0] = h
    c.u[env, col] = x * wp.max(1.0 - c.theta[env, slot, 0] * h, 0.0)


class Cogging(Effect):
    """Cogging (torque ripple) of a motor: a torque periodic in the motor angle, n periods per revolution."""

    name = "cogging"
    title = "motor cogging"
    stages = ("motor",)
    index = "motor"
    params = (Param("a_s", "N*m", -10.0, 10.0, 0.0, ((-1.5, -0.4), (0.4, 1.5)), doc="sine amplitude"),
              Param("a_c", "N*m", -10.0, 10.0, 0.0, ((-1.5, -0.4), (0.4, 1.5)), doc="cosine amplitude"),
              Param("n", "1/rev", 1.0, 24.0, 6.0, ((4.0, 8.0),), nuisance=True, discrete=True,
                    doc="periods per motor revolution (an integer: a design parameter of the motor)"))
    channels = ("tau_j", "enc_err")
    current_sensed = False  # a torque of the magnets at the shaft, not a current
    description = ("The motor's magnets and slots make a torque ripple periodic in the motor angle theta_m = "
                   "(A^T q)_i: u' = u + a_s sin(n theta_m) + a_c cos(n theta_m), n periods per revolution "
                   "(amplitude sqrt(a_s^2 + a_c^2)). n is an integer set by the motor's slots and poles: the "
                   "screening picks it from the residual's periodogram in the motor angle (n = 1 .. 24) and the fit "
                   "holds it there; a_s and a_c are fitted. The ripple is no current: the current sensor (tau_m) "
                   "does not see it, the joint torques and the motion do.")
    excitation = "slow motion over several motor revolutions at low load"
    warp = {"motor": cogging_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        th = motor_angle(inputs, joint)[None, :]
        n = np.round(theta[:, 2])[:, None]
        sig.u[:, :, joint] += theta[:, 0][:, None] * np.sin(n * th) + theta[:, 1][:, None] * np.cos(n * th)


class ThermalDerating(Effect):
    """The torque a motor produces per command falls as it heats: u' = u (1 - alpha H), H ~ low-pass of u^2."""

    name = "thermal_derating"
    title = "thermal derating"
    stages = ("motor",)
    index = "motor"
    params = (Param("alpha", "1/(N*m)^2", 0.0, 0.01, 0.0, ((2e-4, 8e-4),), doc="derating per unit heat"),
              Param("T_th", "s", 0.5, 600.0, 20.0, ((5.0, 60.0),), nuisance=True, doc="thermal time constant"))
    channels = ("tau_j", "enc_err")
    current_sensed = False  # the torque per ampere falls; the driver's current does not
    description = ("Copper and magnets lose torque constant with temperature. The heat follows the power "
                   "dissipated, ~u^2: H[t] = a H[t-1] + (1 - a) u[t]^2, a = T_th / (T_th + dt), H = 0 (cold) at the "
                   "start; the motor applies u' = u max(1 - alpha H, 0). A residual that grows with the time "
                   "integral of the squared torque is its signature. The driver still delivers the commanded "
                   "current, so the current sensor (tau_m) does not see the loss; the joint torques do.")
    excitation = "a long run at high torque (minutes), then the same motion cold"
    warp = {"motor": thermal_derating_wp}
    state_floats = 1

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.u[:, :, joint]
        C = x.shape[0]
        alpha = np.broadcast_to(theta[:, 0], (C,))
        T = np.broadcast_to(theta[:, 1], (C,))
        out = np.empty_like(x)
        for k in range(C):
            a = float(T[k] / (T[k] + inputs.dt))
            h = lfilter([1.0 - a], [1.0, -a], x[k] ** 2)  # zero initial state: a cold motor
            out[k] = x[k] * np.maximum(1.0 - alpha[k] * h, 0.0)
        sig.u[:, :, joint] = out
