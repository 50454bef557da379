"""Tendon and encoder effects (stage "encoder", motor columns): stiffness error, slack, backlash.

They change what the motor encoders read relative to the joint encoders, enc = theta_m - A^T q
(rad, motor side), which the workbench compares with the model's prediction.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from legged_tendon.actuator.effects.base import Effect, Param
from legged_tendon.actuator.effects.context import ChainCtx

BACKLASH_GAIN = 5.0  # the motor crosses the gap while the drum moves b / BACKLASH_GAIN after a reversal
SLACK_WIDTH = 0.01  # tau_w = SLACK_WIDTH * motor peak torque: how fast the slack switches sides
_BACKLASH_GAIN = wp.constant(BACKLASH_GAIN)
_SLACK_WIDTH = wp.constant(SLACK_WIDTH)


@wp.func
def tendon_stiffness_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    r = c.r_m[col]
    c.enc[env, col] = c.enc[env, col] + (1.0 / c.theta[env, slot, 0] - 1.0) / (c.K0 * r * r) * c.tau_prev[env, col]


@wp.func
def tendon_slack_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    tw = _SLACK_WIDTH * c.peak_m[col]
    c.enc[env, col] = c.enc[env, col] + c.theta[env, slot, 0] / c.r_m[col] * wp.tanh(c.tau_prev[env, col] / tw)


@wp.func
def backlash_wp(c: ChainCtx, env: int, leg: int, col: int, slot: int):
    """Play operator on the drum position y = (A^T q)[col]; state: [offset, previous y, started]."""
    i = col - leg * c.M
    y = float(0.0)
    for j in range(c.M):
        y += c.A[leg, j, i] * c.q[env, leg * c.M + j]
    if c.state[env, slot, 2] == 0.0:
        c.state[env, slot, 0] = 0.0
        c.state[env, slot, 1] = y
        c.state[env, slot, 2] = 1.0
    half = 0.5 * c.theta[env, slot, 0]
    o = wp.clamp(c.state[env, slot, 0] + _BACKLASH_GAIN * (y - c.state[env, slot, 1]), -half, half)
    c.state[env, slot, 0] = o
    c.state[env, slot, 1] = y
    c.enc[env, col] = c.enc[env, col] + o


class TendonStiffness(Effect):
    """Tendon stiffness different from the parameter file's K: K_true = s K."""

    name = "tendon_stiffness"
    title = "tendon stiffness error"
    stages = ("encoder",)
    index = "motor"
    params = (Param("s", "1", 0.2, 5.0, 1.0, ((0.6, 0.85), (1.25, 1.6)), doc="true / nominal tendon stiffness"),)
    channels = ("enc_err",)
    excitation = "large torques in both directions with the joint held"
    warp = {"encoder": tendon_stiffness_wp}
    description = ("The tendon of motor i stretches by tau_m / (s K r_m^2) (motor side) instead of "
                   "tau_m / (K r_m^2): the encoders read an extra (1/s - 1) tau_m / (K r_m^2). Tendon motors only.")

    def applicable(self, inputs, joint):
        return bool(inputs.tendon[joint])

    def apply(self, stage, sig, theta, joint, inputs):
        c = (1.0 / theta[:, 0][:, None] - 1.0) / (inputs.K * inputs.r_m[joint] ** 2)
        sig.enc[:, :, joint] += c * sig.tau_enc[:, :, joint]



class TendonSlack(Effect):
    """Slack in a tendon: the motor travels the slack before the cable on the loaded side is taut."""

    name = "tendon_slack"
    title = "tendon slack"
    stages = ("encoder",)
    index = "motor"
    params = (Param("s_len", "m", 0.0, 0.005, 0.0, ((0.0004, 0.0015),), doc="cable slack length"),)
    channels = ("enc_err",)
    excitation = "torque reversals with the joint held"
    warp = {"encoder": tendon_slack_wp}
    description = ("A slack of length s_len in the cable pair: the motor leads (or trails) the drum by s_len / r_m "
                   "depending on which cable carries the load: enc += (s_len / r_m) tanh(tau_m / tau_w), "
                   "tau_w = 1 % of the motor's peak torque. Tendon motors only.")

    def applicable(self, inputs, joint):
        return bool(inputs.tendon[joint])

    def apply(self, stage, sig, theta, joint, inputs):
        tw = SLACK_WIDTH * inputs.peak_m[joint]
        amp = theta[:, 0][:, None] / inputs.r_m[joint]
        sig.enc[:, :, joint] += amp * np.tanh(sig.tau_enc[:, :, joint] / tw)



def play(y: np.ndarray, half: np.ndarray, gain: float = BACKLASH_GAIN) -> np.ndarray:
    """Backlash offset o[t] = clip(o[t-1] + gain (y[t] - y[t-1]), -half, half), o[-1] = 0, for C half-widths.

    Args:
        y: (T,) drum position (motor-side rad).
        half: (C,) half gap width, rad.
    Returns:
        (C, T) offsets.
    """
    dy = np.diff(y, prepend=y[0]) * gain
    C, T = half.shape[0], y.shape[0]
    out = np.empty((C, T))
    if C == 1:
        h = float(half[0])
        o = 0.0
        row = out[0]
        for t in range(T):
            o += dy[t]
            o = h if o > h else (max(o, -h))
            row[t] = o
        return out
    o = np.zeros(C)
    for t in range(T):
        o = np.clip(o + dy[t], -half, half)
        out[:, t] = o
    return out


class Backlash(Effect):
    """Backlash (play) between a motor and its drum: the offset flips when the motion reverses."""

    name = "backlash"
    title = "backlash"
    stages = ("encoder",)
    index = "motor"
    params = (Param("b", "rad", 0.0, 0.3, 0.0, ((0.02, 0.06),), doc="gap width, motor side"),)
    screen = "profile"
    profile_param = "b"
    channels = ("enc_err",)
    excitation = "motion reversals at low load"
    warp = {"encoder": backlash_wp}
    state_floats = 3
    description = ("A gap of width b between motor and drum (gear or capstan play): the motor leads the drum by "
                   "b/2 in the direction of motion and crosses the gap after a reversal (play operator on the "
                   f"drum position A^T q with gain {BACKLASH_GAIN:g}): enc += o, o = clip(o + g dy, -b/2, b/2).")

    def apply(self, stage, sig, theta, joint, inputs):
        leg, i = inputs.leg_of(joint)
        base = leg * inputs.M
        y = inputs.q[:, base: base + inputs.M] @ inputs.A[:, i]
        half = 0.5 * np.broadcast_to(theta[:, 0], (sig.enc.shape[0],))
        sig.enc[:, :, joint] += play(y, np.ascontiguousarray(half))
