"""Effects on the motor command (motor columns): delay and lag of the command (stage "command", before
the controller's clip) and the driver's dead band (stage "motor", on the clipped command the driver
receives)."""

from __future__ import annotations

import math

import numpy as np
import warp as wp
from scipy.signal import lfilter

from legged_tendon.actuator.effects.base import Effect, Param
from legged_tendon.actuator.effects.context import ChainCtx

DELAY_MAX = 0.05  # s, upper bound of the delay parameter (sizes the Warp delay line)
_DELAY_MAX = wp.constant(DELAY_MAX)


def delay_line_length(dt: float) -> int:
    """Samples the Warp delay line holds at chain step ``dt`` (s): enough for DELAY_MAX plus interpolation."""
    return int(math.ceil(DELAY_MAX / dt - 1e-9)) + 2


@wp.func
def delay_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    """u'(t) = u(t - d), linear interpolation; state: [write index, started, delay line ...]."""
    H = int(wp.ceil(_DELAY_MAX / c.dt - 1.0e-9)) + 2
    x = c.u[env, col]
    if c.state[env, slot, 1] == 0.0:  # first step after a reset: the past holds the first command
        for h in range(H):
            c.state[env, slot, 2 + h] = x
        c.state[env, slot, 0] = 0.0
        c.state[env, slot, 1] = 1.0
    p = int(c.state[env, slot, 0])
    c.state[env, slot, 2 + p] = x
    shift = c.theta[env, slot, 0] / c.dt
    n0 = int(wp.floor(shift))
    f = shift - float(n0)
    i0 = (p - n0 + 2 * H) % H
    i1 = (p - n0 - 1 + 2 * H) % H
    c.u[env, col] = (1.0 - f) * c.state[env, slot, 2 + i0] + f * c.state[env, slot, 2 + i1]
    c.state[env, slot, 0] = float((p + 1) % H)


@wp.func
def motor_lag_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    """u'[t] = a u'[t-1] + (1 - a) u[t], a = T_m / (T_m + dt); steady start; state: [u'[t-1], started]."""
    x = c.u[env, col]
    tm = c.theta[env, slot, 0]
    a = tm / (tm + c.dt)
    y = x
    if c.state[env, slot, 1] != 0.0:
        y = a * c.state[env, slot, 0] + (1.0 - a) * x
    c.state[env, slot, 0] = y
    c.state[env, slot, 1] = 1.0
    c.u[env, col] = y


@wp.func
def dead_zone_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    """u' = sign(u) max(|u| - delta, 0)."""
    x = c.u[env, col]
    c.u[env, col] = wp.sign(x) * wp.max(wp.abs(x) - c.theta[env, slot, 0], 0.0)


class Delay(Effect):
    """Pure transport delay of the motor command: u'(t) = u(t - d), linear interpolation between samples."""

    name = "delay"
    title = "pure delay"
    stages = ("command",)
    index = "motor"
    params = (Param("d", "s", 0.0, DELAY_MAX, 0.0, ((0.004, 0.02),), doc="command transport delay"),)
    # the cost is piecewise quadratic in d (linear interpolation between samples): a local minimum in every
    # sample interval, so the screening and the fit's start search a grid of d instead of following a gradient
    screen = "profile"
    profile_param = "d"
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The motor applies the command d seconds late (bus and driver latency): u'(t) = u(t - d), "
                   "fractional delays by linear interpolation; the first sample is held before the log starts.")
    excitation = "fast command changes (steps, or a chirp to tens of Hz): a delay shifts the response without changing its amplitude"
    warp = {"command": delay_wp}

    def state_size(self, dt: float) -> int:
        return 2 + delay_line_length(dt)

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.u[:, :, joint]
        C, T = x.shape
        shift = np.broadcast_to(theta[:, 0] / inputs.dt, (C,))
        idx = np.clip(np.arange(T)[None, :] - shift[:, None], 0.0, T - 1.0)
        i0 = np.minimum(np.floor(idx).astype(np.int64), T - 2)
        f = idx - i0
        rows = np.arange(C)[:, None]
        sig.u[:, :, joint] = (1.0 - f) * x[rows, i0] + f * x[rows, i0 + 1]


class MotorLag(Effect):
    """First-order lag of the motor torque loop: T du'/dt = u - u' (backward-Euler discretisation)."""

    name = "motor_lag"
    title = "first-order motor lag"
    stages = ("command",)
    index = "motor"
    params = (Param("T_m", "s", 0.0, 0.1, 0.0, ((0.006, 0.03),), doc="torque-loop time constant"),)
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The current (torque) loop of the motor driver responds with a first-order lag of time "
                   "constant T_m, discretised with backward Euler (stable, exact at T_m = 0 and differentiable "
                   "there): u'[t] = a u'[t-1] + (1 - a) u[t], a = T_m / (T_m + dt), starting in steady state on "
                   "the first command.")
    excitation = "fast command changes (steps, or a chirp to tens of Hz): a lag rounds the response and lowers its amplitude with frequency"
    warp = {"command": motor_lag_wp}
    state_floats = 2

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.u[:, :, joint]
        C = x.shape[0]
        tm = np.broadcast_to(theta[:, 0], (C,))
        out = np.empty_like(x)
        for c in range(C):
            a = float(tm[c] / (tm[c] + inputs.dt))
            if a == 0.0:
                out[c] = x[c]
                continue
            out[c] = lfilter([1.0 - a], [1.0, -a], x[c], zi=[a * x[c, 0]])[0]
        sig.u[:, :, joint] = out


class DeadZone(Effect):
    """Dead band of the motor driver: commands below delta are not applied, larger ones reduced by it.

    It acts on the command after the controller's clip (the driver receives the clipped command) and
    before the motor strength and the (1 - lambda) attenuation."""

    name = "dead_zone"
    title = "driver dead zone"
    stages = ("motor",)
    index = "motor"
    params = (Param("delta", "N*m", 0.0, 20.0, 0.0, ((0.8, 2.5),), doc="dead-band half width, motor side"),)
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The driver ignores small commands (PWM dead time, deadband): u' = sign(u) max(|u| - delta, 0) "
                   "on the clipped command it receives.")
    excitation = "small commands around zero with the joint held still"
    warp = {"motor": dead_zone_wp}

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.u[:, :, joint]
        delta = theta[:, 0][:, None]
        sig.u[:, :, joint] = np.sign(x) * np.maximum(np.abs(x) - delta, 0.0)
