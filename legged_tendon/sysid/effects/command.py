"""Effects on the motor command (motor columns): delay and lag of the command (stage "command", before
the controller's clip) and the driver's dead band (stage "motor", on the clipped command the driver
receives; the simulator's plant has the same dead zone, ``kernels.plant_effects_ref``)."""

from __future__ import annotations

import numpy as np
from scipy.signal import lfilter

from legged_tendon.sysid.effects.base import Effect, Evidence, Param
from legged_tendon.sysid.evidence import binned, ccf


def _peak_lag(lags: np.ndarray, rho: np.ndarray) -> float:
    """Lag of the maximum of rho with parabolic sub-sample interpolation (samples)."""
    k = int(np.argmax(rho))
    if 0 < k < rho.size - 1:
        a, b, c = rho[k - 1], rho[k], rho[k + 1]
        den = a - 2 * b + c
        return float(lags[k] + (0.5 * (a - c) / den if den != 0 else 0.0))
    return float(lags[k])


def _ccf_evidence(view, joint: int, what: str) -> Evidence | None:
    if not view.has("tau_m"):
        return None
    dt = view.inputs.dt
    r = view.r("tau_m", joint)
    y = r + view.x(view.signals.tau_m, joint)
    u = view.x(view.inputs.tau_cmd, joint)
    maxlag = max(5, round(0.04 / dt))
    lags, rho = ccf(r, u, maxlag)
    lags_y, rho_y = ccf(y, u, maxlag)
    _, rho_d = ccf(r, np.gradient(u), 0)
    lag_ms = _peak_lag(lags_y, rho_y) * dt * 1e3
    text = (f"measured tau_m[{view.inputs.joint_names[joint]}] follows the command with a lag of {lag_ms:.1f} ms "
            f"(peak of their cross-correlation; the model has none); the residual correlates with the command's rate "
            f"of change, rho = {rho_d[0]:+.2f} (a {what} makes it negative)")
    return Evidence("corr(r, du/dt)", float(rho_d[0]), text,
                    {"kind": "ccf", "x": lags * dt * 1e3, "y": rho, "xlabel": "lag k (ms)",
                     "ylabel": "corr(residual[t], command[t - k])", "band": 1.96 / np.sqrt(r.shape[0])})


class Delay(Effect):
    """Pure transport delay of the motor command: u'(t) = u(t - d), linear interpolation between samples."""

    name = "delay"
    title = "pure delay"
    stages = ("command",)
    index = "motor"
    params = (Param("d", "s", 0.0, 0.05, 0.0, ((0.004, 0.02),), doc="command transport delay"),)
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The motor applies the command d seconds late (bus and driver latency): u'(t) = u(t - d), "
                   "fractional delays by linear interpolation; the first sample is held before the log starts.")

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.u[:, :, joint]
        C, T = x.shape
        shift = np.broadcast_to(theta[:, 0] / inputs.dt, (C,))
        idx = np.clip(np.arange(T)[None, :] - shift[:, None], 0.0, T - 1.0)
        i0 = np.minimum(np.floor(idx).astype(np.int64), T - 2)
        f = idx - i0
        rows = np.arange(C)[:, None]
        sig.u[:, :, joint] = (1.0 - f) * x[rows, i0] + f * x[rows, i0 + 1]

    def signature(self, view, joint):
        return _ccf_evidence(view, joint, "delay")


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

    def signature(self, view, joint):
        return _ccf_evidence(view, joint, "lag")


class DeadZone(Effect):
    """Dead band of the motor driver: commands below delta are not applied, larger ones reduced by it.

    It acts on the command after the controller's clip (the driver receives the clipped command) and
    before the (1 - lambda) attenuation, as the simulator's plant does."""

    name = "dead_zone"
    title = "driver dead zone"
    stages = ("motor",)
    index = "motor"
    params = (Param("delta", "N*m", 0.0, 20.0, 0.0, ((0.8, 2.5),), doc="dead-band half width, motor side"),)
    channels = ("tau_m", "tau_j", "enc_err")
    description = ("The driver ignores small commands (PWM dead time, deadband): u' = sign(u) max(|u| - delta, 0) "
                   "on the clipped command it receives.")

    def apply(self, stage, sig, theta, joint, inputs):
        x = sig.u[:, :, joint]
        delta = theta[:, 0][:, None]
        sig.u[:, :, joint] = np.sign(x) * np.maximum(np.abs(x) - delta, 0.0)

    def signature(self, view, joint):
        if not view.has("tau_m"):
            return None
        r = view.r("tau_m", joint)
        u = view.x(view.inputs.tau_cmd, joint)
        b = binned(u, r)
        slope = float(np.mean(np.sign(u) * r))
        text = (f"residual of tau_m[{view.inputs.joint_names[joint]}] opposes the command's sign "
                f"(mean r*sign(u) = {slope:+.3g} N*m; a dead band gives a negative value)")
        return Evidence("mean r sign(u)", slope, text,
                        {"kind": "binned", **b, "xlabel": "command u (N*m)", "ylabel": "mean residual tau_m (N*m)"})
