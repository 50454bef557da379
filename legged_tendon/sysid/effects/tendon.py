"""Tendon and encoder effects (stage "encoder", motor columns): stiffness error, slack, backlash.

They change what the motor encoders read relative to the joint encoders, enc = theta_m - A^T q
(rad, motor side), which the workbench compares with the model's prediction.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.sysid.effects.base import Effect, Evidence, Param
from legged_tendon.sysid.evidence import binned, event_locked, regress, reversals

BACKLASH_GAIN = 5.0  # the motor crosses the gap while the drum moves b / BACKLASH_GAIN after a reversal


class TendonStiffness(Effect):
    """Tendon stiffness different from the parameter file's K: K_true = s K."""

    name = "tendon_stiffness"
    title = "tendon stiffness error"
    stages = ("encoder",)
    index = "motor"
    params = (Param("s", "1", 0.2, 5.0, 1.0, ((0.6, 0.85), (1.25, 1.6)), doc="true / nominal tendon stiffness"),)
    channels = ("enc_err",)
    description = ("The tendon of motor i stretches by tau_m / (s K r_m^2) (motor side) instead of "
                   "tau_m / (K r_m^2): the encoders read an extra (1/s - 1) tau_m / (K r_m^2). Tendon motors only.")

    def applicable(self, inputs, joint):
        return bool(inputs.tendon[joint])

    def apply(self, stage, sig, theta, joint, inputs):
        c = (1.0 / theta[:, 0][:, None] - 1.0) / (inputs.K * inputs.r_m[joint] ** 2)
        sig.enc[:, :, joint] += c * sig.tau_m_prev[:, :, joint]

    def signature(self, view, joint):
        if not view.has("enc_err"):
            return None
        r = view.r("enc_err", joint)
        tau = view.x(view.signals.tau_m_prev, joint)
        slope = float(regress(r, [tau, np.ones_like(tau)])[0])
        nominal = 1.0 / (view.inputs.K * view.inputs.r_m[joint] ** 2)
        text = (f"encoder residual of motor {view.inputs.joint_names[joint]} is proportional to its torque: "
                f"{slope:+.3g} rad/(N*m) = {slope / nominal:+.2f} x the nominal compliance")
        return Evidence("compliance error / nominal", slope / nominal, text,
                        {"kind": "binned", **binned(tau, r), "xlabel": "motor torque (N*m)",
                         "ylabel": "mean encoder residual (rad)"})


class TendonSlack(Effect):
    """Slack in a tendon: the motor travels the slack before the cable on the loaded side is taut."""

    name = "tendon_slack"
    title = "tendon slack"
    stages = ("encoder",)
    index = "motor"
    params = (Param("s_len", "m", 0.0, 0.005, 0.0, ((0.0004, 0.0015),), doc="cable slack length"),)
    channels = ("enc_err",)
    description = ("A slack of length s_len in the cable pair: the motor leads (or trails) the drum by s_len / r_m "
                   "depending on which cable carries the load: enc += (s_len / r_m) tanh(tau_m / tau_w), "
                   "tau_w = 1 % of the motor's peak torque. Tendon motors only.")

    def applicable(self, inputs, joint):
        return bool(inputs.tendon[joint])

    def apply(self, stage, sig, theta, joint, inputs):
        tw = 0.01 * inputs.peak_m[joint]
        amp = theta[:, 0][:, None] / inputs.r_m[joint]
        sig.enc[:, :, joint] += amp * np.tanh(sig.tau_m_prev[:, :, joint] / tw)

    def signature(self, view, joint):
        if not view.has("enc_err"):
            return None
        r = view.r("enc_err", joint)
        tau = view.x(view.signals.tau_m_prev, joint)
        step = float(np.mean(r[tau > 0]) - np.mean(r[tau < 0])) if (tau > 0).any() and (tau < 0).any() else 0.0
        text = (f"encoder residual of motor {view.inputs.joint_names[joint]} steps by {step:+.3g} rad where the "
                "torque changes sign (slack gives a positive step)")
        return Evidence("step at tau = 0 (rad)", step, text,
                        {"kind": "binned", **binned(tau, r), "xlabel": "motor torque (N*m)",
                         "ylabel": "mean encoder residual (rad)"})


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
    description = ("A gap of width b between motor and drum (gear or capstan play): the motor leads the drum by "
                   "b/2 in the direction of motion and crosses the gap after a reversal (play operator on the "
                   f"drum position A^T q with gain {BACKLASH_GAIN:g}): enc += o, o = clip(o + g dy, -b/2, b/2).")

    def apply(self, stage, sig, theta, joint, inputs):
        leg, i = inputs.leg_of(joint)
        base = leg * inputs.M
        y = inputs.q[:, base: base + inputs.M] @ inputs.A[:, i]
        half = 0.5 * np.broadcast_to(theta[:, 0], (sig.enc.shape[0],))
        sig.enc[:, :, joint] += play(y, np.ascontiguousarray(half))

    def signature(self, view, joint):
        if not view.has("enc_err"):
            return None
        inp = view.inputs
        w = inp.w_m[:, joint]
        r_full = view.residual["enc_err"][:, joint]
        valid = view.mask & np.isfinite(r_full)
        up, down = reversals(w, view.mask, min_speed=0.05 * float(np.quantile(np.abs(w), 0.9)) + 1e-9)
        win = max(3, round(0.05 / inp.dt))
        r0 = np.where(valid, r_full, 0.0)
        eu, ed = event_locked(r0, up, win, valid), event_locked(r0, down, win, valid)
        jump = float(np.nanmean(eu[win + 1:]) - np.nanmean(eu[:win]) - (np.nanmean(ed[win + 1:]) - np.nanmean(ed[:win])))
        text = (f"encoder residual of motor {inp.joint_names[joint]} jumps at velocity reversals: {jump / 2:+.3g} rad "
                f"on average ({up.size} + {down.size} reversals; backlash gives a positive jump)")
        t_ms = (np.arange(-win, win + 1) * inp.dt * 1e3)
        return Evidence("event-locked jump (rad)", jump / 2, text,
                        {"kind": "event", "x": t_ms, "series": {"reversal - to +": eu, "reversal + to -": ed},
                         "xlabel": "time from velocity reversal (ms)", "ylabel": "mean encoder residual (rad)"})
