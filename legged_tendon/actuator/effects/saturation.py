"""Saturation effects (stage "motor", motor columns): current limit and torque-speed line."""

from __future__ import annotations

import numpy as np
import warp as wp

from legged_tendon.actuator.effects.base import Effect, Param
from legged_tendon.actuator.effects.context import ChainCtx


@wp.func
def current_saturation_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    cap = c.theta[env, slot, 0] * c.peak_m[col]
    c.u[env, col] = wp.clamp(c.u[env, col], -cap, cap)


@wp.func
def torque_speed_saturation_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    w = c.w_m[env, col]
    x = c.u[env, col]
    cap = c.peak_m[col] * wp.max(1.0 - c.theta[env, slot, 0] * wp.abs(w), 0.0)
    if x * w > 0.0:
        c.u[env, col] = wp.clamp(x, -cap, cap)


class CurrentSaturation(Effect):
    """Current limit of the driver below the motor's peak torque: |u'| <= rho * tau_peak."""

    name = "current_saturation"
    title = "current saturation"
    stages = ("motor",)
    index = "motor"
    params = (Param("rho", "1", 0.2, 1.0, 1.0, ((0.45, 0.75),), doc="current limit / peak torque"),)
    screen = "profile"
    profile_param = "rho"
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The driver's current limit caps the motor torque at rho times the peak torque of the "
                   "parameter file: u' = clip(u, -rho tau_pk, rho tau_pk). rho = 1 is the nominal chain "
                   "(its clip bound never exceeds tau_pk).")
    excitation = "large commands at standstill"
    warp = {"motor": current_saturation_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        cap = theta[:, 0][:, None] * inputs.peak_m[joint]
        x = sig.u[:, :, joint]
        sig.u[:, :, joint] = np.clip(x, -cap, cap)


class TorqueSpeedSaturation(Effect):
    """Back-EMF limit: in the driving quadrants |u'| <= tau_pk (1 - g |omega_m|)."""

    name = "torque_speed_saturation"
    title = "torque-speed saturation"
    stages = ("motor",)
    index = "motor"
    params = (Param("g", "s/rad", 0.0, 0.2, 0.0, ((0.06, 0.09),),
                    doc="inverse no-load speed 1/omega_0 of the torque-speed line"),)
    screen = "profile"
    profile_param = "g"
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The supply voltage limits the torque a motor can produce while it turns in the direction of "
                   "the torque: the DC-motor line from the peak torque at standstill to zero at the no-load "
                   "speed omega_0 = 1/g (below the parameter file's max_speed when the supply voltage is lower "
                   "than the motor's rating). Where u * omega_m > 0: u' = clip(u, +-tau_pk max(1 - g |omega_m|, 0)); "
                   "braking quadrants are not limited.")
    excitation = "large commands while the motor turns fast in the direction of the torque"
    warp = {"motor": torque_speed_saturation_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        w = inputs.w_m[:, joint][None, :]
        x = sig.u[:, :, joint]
        cap = inputs.peak_m[joint] * np.maximum(1.0 - theta[:, 0][:, None] * np.abs(w), 0.0)
        driving = x * w > 0.0
        sig.u[:, :, joint] = np.where(driving, np.clip(x, -cap, cap), x)
