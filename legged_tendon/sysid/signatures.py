"""Signature tests of the library effects: what each effect's residual looks like, as a statistic, a
sentence and the data of a plot (:class:`Evidence`).

A signature belongs to the workbench's diagnosis, not to the effect's physics, so it is registered by
effect name: ``@register_signature("my_effect")`` on a function ``(view, joint) -> Evidence | None``.
An effect without a signature still takes part in the diagnosis; the report then shows the generic
residual plot.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from legged_tendon.sysid.evidence import (
    ResidualView,
    binned,
    ccf,
    corr,
    event_locked,
    plane,
    regress,
    reversals,
    symmetric_log_edges,
)


@dataclass(frozen=True)
class Evidence:
    """What a signature test found: a statistic, a sentence and the data of the plot that shows it.

    Attributes:
        statistic: name of the statistic (e.g. "corr(r, sign(qd))").
        value: its value.
        text: one sentence for the report.
        plot: plot kind and data for :mod:`legged_tendon.sysid.plots` (``{"kind": "binned", ...}``).
    """

    statistic: str
    value: float
    text: str
    plot: dict[str, Any] = field(default_factory=dict)


Signature = Callable[[ResidualView, int], "Evidence | None"]
_SIGNATURES: dict[str, Signature] = {}


def register_signature(name: str) -> Callable[[Signature], Signature]:
    """Decorator: register ``fn(view, joint) -> Evidence | None`` as the signature test of effect ``name``."""
    def deco(fn: Signature) -> Signature:
        _SIGNATURES[name] = fn
        return fn
    return deco


def signature(name: str, view: ResidualView, joint: int) -> Evidence | None:
    """The signature test of effect ``name`` on ``view`` at column ``joint`` (None: the effect has none)."""
    fn = _SIGNATURES.get(name)
    return None if fn is None else fn(view, joint)


# ---------------------------------------------------------------------------------------- command
def _peak_lag(lags: np.ndarray, rho: np.ndarray) -> float:
    """Lag of the maximum of rho with parabolic sub-sample interpolation (samples)."""
    k = int(np.argmax(rho))
    if 0 < k < rho.size - 1:
        a, b, c = rho[k - 1], rho[k], rho[k + 1]
        den = a - 2 * b + c
        return float(lags[k] + (0.5 * (a - c) / den if den != 0 else 0.0))
    return float(lags[k])


def _ccf_evidence(view: ResidualView, joint: int, what: str) -> Evidence | None:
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


@register_signature("delay")
def _delay(view: ResidualView, joint: int) -> Evidence | None:
    return _ccf_evidence(view, joint, "delay")


@register_signature("motor_lag")
def _motor_lag(view: ResidualView, joint: int) -> Evidence | None:
    return _ccf_evidence(view, joint, "lag")


@register_signature("dead_zone")
def _dead_zone(view: ResidualView, joint: int) -> Evidence | None:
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


# ---------------------------------------------------------------------------------------- friction
def _velocity_evidence(view: ResidualView, joint: int, stat: str) -> Evidence | None:
    if not view.has("tau_j"):
        return None
    r = view.r("tau_j", joint)
    qd = view.x(view.inputs.qd, joint)
    rho = corr(r, np.sign(qd))
    b = binned(qd, r, edges=symmetric_log_edges(qd))
    text = (f"tau_j[{view.inputs.joint_names[joint]}] residual vs joint velocity: corr(r, sign(qd)) = {rho:+.2f} "
            f"({stat})")
    return Evidence("corr(r, sign(qd))", rho, text,
                    {"kind": "binned", **b, "xlabel": "joint velocity (rad/s)", "ylabel": "mean residual tau_j (N*m)",
                     "xscale": "symlog"})


@register_signature("coulomb_viscous")
def _coulomb_viscous(view: ResidualView, joint: int) -> Evidence | None:
    return _velocity_evidence(view, joint, "Coulomb friction gives a negative step at qd = 0")


@register_signature("stribeck")
def _stribeck(view: ResidualView, joint: int) -> Evidence | None:
    return _velocity_evidence(view, joint, "a Stribeck bump is a residual peak at low |qd|")


# ---------------------------------------------------------------------------------------- saturation
def _plane_evidence(view: ResidualView, joint: int, cap: str) -> Evidence | None:
    if not view.has("tau_m"):
        return None
    r = view.r("tau_m", joint)
    w = view.x(view.inputs.w_m, joint)
    u = view.x(view.signals.u, joint)
    grid = plane(w, u, r)
    hi = np.abs(u) > 0.5 * np.max(np.abs(u))
    share = float(np.sum(r[hi] ** 2) / max(np.sum(r**2), 1e-300))
    text = (f"{100 * share:.0f} % of the tau_m[{view.inputs.joint_names[joint]}] residual energy sits at "
            f"|u| > half the largest command ({100 * hi.mean():.0f} % of the samples): the {cap} region "
            "of the (omega, tau) plane")
    return Evidence("residual share at high torque", share, text,
                    {"kind": "plane", **grid, "xlabel": "motor velocity (rad/s)",
                     "ylabel": "command after clip (N*m)", "zlabel": "mean residual tau_m (N*m)"})


@register_signature("current_saturation")
def _current_saturation(view: ResidualView, joint: int) -> Evidence | None:
    return _plane_evidence(view, joint, "current-limit (high |tau|)")


@register_signature("torque_speed_saturation")
def _torque_speed_saturation(view: ResidualView, joint: int) -> Evidence | None:
    return _plane_evidence(view, joint, "driving, high-speed")


# ---------------------------------------------------------------------------------------- transmission
@register_signature("coupling_error")
def _coupling_error(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("tau_j"):
        return None
    inp = view.inputs
    leg, _ = inp.leg_of(joint)
    base = leg * inp.M
    r = view.r("tau_j", joint)
    cols = [view.x(view.signals.tau_m, base + cj) for cj in inp.coupled]
    coef = regress(r, cols) / inp.k[joint]
    names = [inp.joint_names[base + cj] for cj in inp.coupled]
    text = (f"tau_j[{inp.joint_names[joint]}] residual regressed on the coupled motor torques: dJ ~ "
            + ", ".join(f"{c:+.3f} ({n})" for c, n in zip(coef, names)))
    return Evidence("|dJ| (regression)", float(np.linalg.norm(coef)), text,
                    {"kind": "bars", "labels": names, "y": coef, "ylabel": "regression coefficient dJ"})


@register_signature("asymmetric_efficiency")
def _asymmetric_efficiency(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("tau_j"):
        return None
    r = view.r("tau_j", joint)
    tau = view.x(view.signals.tau_j, joint)
    qd = view.x(view.inputs.qd, joint)
    drive = tau * qd > 0
    sf = float(regress(r[drive], [tau[drive]])[0]) if drive.sum() > 10 else 0.0
    sb = float(regress(r[~drive], [tau[~drive]])[0]) if (~drive).sum() > 10 else 0.0
    text = (f"tau_j[{view.inputs.joint_names[joint]}] residual / torque: {sf:+.3f} while driving, {sb:+.3f} "
            "while back-driven (efficiency loss: negative when driving)")
    bd, bb = binned(tau[drive], r[drive]), binned(tau[~drive], r[~drive])
    return Evidence("slope driving - slope back-driven", sf - sb, text,
                    {"kind": "binned2", "series": {"driving": bd, "back-driven": bb},
                     "xlabel": "joint torque (N*m)", "ylabel": "mean residual tau_j (N*m)"})


@register_signature("capstan_friction")
def _capstan_friction(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("tau_j"):
        return None
    r = view.r("tau_j", joint)
    tau = view.x(view.signals.tau_j, joint)
    s = np.sign(view.x(view.inputs.qd, joint))
    b = binned(np.abs(tau), -r * s)
    slope = float(regress(-r * s, [np.abs(tau), np.ones_like(tau)])[0])
    text = (f"friction-like residual -r sign(qd) of tau_j[{view.inputs.joint_names[joint]}] grows with |tau_j| "
            f"(slope {slope:+.3f}; capstan friction gives a positive slope above the pretension)")
    return Evidence("slope of -r sign(qd) vs |tau|", slope, text,
                    {"kind": "binned", **b, "xlabel": "|joint torque| (N*m)",
                     "ylabel": "mean -residual sign(qd) (N*m)"})


# ---------------------------------------------------------------------------------------- sensor
@register_signature("sensor_offset_scale")
def _sensor_offset_scale(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("tau_j"):
        return None
    r = view.r("tau_j", joint)
    tau = view.x(view.signals.tau_j_meas, joint)
    slope, icpt = regress(r, [tau, np.ones_like(tau)])
    text = (f"tau_j[{view.inputs.joint_names[joint]}] residual is affine in the torque: slope {slope:+.3f}, "
            f"offset {icpt:+.3g} N*m")
    return Evidence("|slope| + |offset|/rms(tau)", float(abs(slope) + abs(icpt) / (np.std(tau) or 1.0)), text,
                    {"kind": "binned", **binned(tau, r), "xlabel": "predicted joint torque (N*m)",
                     "ylabel": "mean residual tau_j (N*m)"})


# ---------------------------------------------------------------------------------------- tendon / encoder
@register_signature("tendon_stiffness")
def _tendon_stiffness(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("enc_err"):
        return None
    r = view.r("enc_err", joint)
    tau = view.x(view.signals.tau_enc, joint)
    slope = float(regress(r, [tau, np.ones_like(tau)])[0])
    nominal = 1.0 / (view.inputs.K * view.inputs.r_m[joint] ** 2)
    text = (f"encoder residual of motor {view.inputs.joint_names[joint]} is proportional to its torque: "
            f"{slope:+.3g} rad/(N*m) = {slope / nominal:+.2f} x the nominal compliance")
    return Evidence("compliance error / nominal", slope / nominal, text,
                    {"kind": "binned", **binned(tau, r), "xlabel": "motor torque (N*m)",
                     "ylabel": "mean encoder residual (rad)"})


@register_signature("tendon_slack")
def _tendon_slack(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("enc_err"):
        return None
    r = view.r("enc_err", joint)
    tau = view.x(view.signals.tau_enc, joint)
    step = float(np.mean(r[tau > 0]) - np.mean(r[tau < 0])) if (tau > 0).any() and (tau < 0).any() else 0.0
    text = (f"encoder residual of motor {view.inputs.joint_names[joint]} steps by {step:+.3g} rad where the "
            "torque changes sign (slack gives a positive step)")
    return Evidence("step at tau = 0 (rad)", step, text,
                    {"kind": "binned", **binned(tau, r), "xlabel": "motor torque (N*m)",
                     "ylabel": "mean encoder residual (rad)"})


@register_signature("backlash")
def _backlash(view: ResidualView, joint: int) -> Evidence | None:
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


# ---------------------------------------------------------------------------------------- motor ripple and heat
def harmonic_amplitudes(angle: np.ndarray, r: np.ndarray, max_n: int = 24) -> np.ndarray:
    """Least-squares amplitude of r on (sin, cos)(n angle) for n = 1 .. max_n (a periodogram in the angle)."""
    out = np.zeros(max_n)
    for n in range(1, max_n + 1):
        X = np.column_stack([np.sin(n * angle), np.cos(n * angle), np.ones_like(angle)])
        coef = np.linalg.lstsq(X, r, rcond=None)[0]
        out[n - 1] = float(np.hypot(coef[0], coef[1]))
    return out


@register_signature("cogging")
def _cogging(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("tau_j"):  # the ripple is no current: the joint torque shows it, the current sensor does not
        return None
    inp = view.inputs
    leg, i = inp.leg_of(joint)
    th = (inp.q[:, leg * inp.M:(leg + 1) * inp.M] @ inp.A[:, i])[view.mask]
    r = view.r("tau_j", joint)
    amp = harmonic_amplitudes(th, r)
    n = int(np.argmax(amp)) + 1
    text = (f"tau_j[{inp.joint_names[joint]}] residual is periodic in the motor angle: {n} per revolution, amplitude "
            f"{amp[n - 1]:.3g} N*m (next largest harmonic {np.sort(amp)[-2]:.3g} N*m)")
    return Evidence("harmonic amplitude (N*m)", float(amp[n - 1]), text,
                    {"kind": "bars", "labels": [str(k) for k in range(1, amp.size + 1)], "y": amp,
                     "ylabel": "residual amplitude per harmonic of the motor angle (N*m)"})


@register_signature("thermal_derating")
def _thermal_derating(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("tau_j"):  # the driver keeps the current: the joint torque shows the loss, tau_m does not
        return None
    inp = view.inputs
    u = view.signals.u[0, :, joint]
    heat = np.cumsum(u**2) * inp.dt
    r = view.r("tau_j", joint)
    x = view.x(view.signals.u, joint)
    h = heat[view.mask]
    rel = -r * np.sign(x)
    rho = corr(rel, h)
    text = (f"the torque of motor {inp.joint_names[joint]} falls short of the command more as heat accumulates: "
            f"corr(-r sign(u), integral u^2 dt) = {rho:+.2f} (derating gives a positive value)")
    return Evidence("corr(-r sign(u), heat)", rho, text,
                    {"kind": "binned", **binned(h, rel), "xlabel": "integral of u^2 dt ((N*m)^2 s)",
                     "ylabel": "mean -residual sign(u) (N*m)"})


@register_signature("joint_spring")
def _joint_spring(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("tau_j"):
        return None
    r = view.r("tau_j", joint)
    q = view.x(view.inputs.q, joint)
    slope = float(regress(r, [q, np.ones_like(q)])[0])
    text = (f"tau_j[{view.inputs.joint_names[joint]}] residual is linear in the joint angle: {slope:+.3g} N*m/rad "
            "(a passive spring gives a negative slope)")
    return Evidence("slope dr/dq (N*m/rad)", slope, text,
                    {"kind": "binned", **binned(q, r), "xlabel": "joint angle (rad)", "ylabel": "mean residual tau_j (N*m)"})


@register_signature("joint_encoder_scale")
def _joint_encoder_scale(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("enc_err"):
        return None
    inp = view.inputs
    leg, r_ = inp.leg_of(joint)
    base = leg * inp.M
    q = view.x(inp.q, joint)
    motors = [m for m in range(inp.M) if inp.A[r_, m] != 0.0]
    slopes = [float(regress(view.r("enc_err", base + m), [q, np.ones_like(q)])[0]) / inp.A[r_, m] for m in motors]
    s = -float(np.mean(slopes))
    names = [inp.joint_names[base + m] for m in motors]
    text = (f"the encoder residuals of the motors on {inp.joint_names[joint]} ({', '.join(names)}) are linear in its "
            f"angle in the ratio of the transmission: a joint-encoder scale error of {s:+.3g}")
    return Evidence("scale error (1)", s, text,
                    {"kind": "bars", "labels": names, "y": np.array(slopes), "ylabel": "slope / A entry (rad/rad)"})


@register_signature("encoder_offset")
def _encoder_offset(view: ResidualView, joint: int) -> Evidence | None:
    if not view.has("enc_err"):
        return None
    r = view.r("enc_err", joint)
    mean = float(np.mean(r))
    share = mean**2 / max(float(np.mean(r * r)), 1e-300)
    t = np.flatnonzero(view.mask) * view.inputs.dt
    text = (f"the encoder residual of motor {view.inputs.joint_names[joint]} is a constant {mean:+.3g} rad ({100 * share:.0f} % "
            "of its mean square), whatever the motion or the torque: a zero offset of the motor encoder")
    return Evidence("mean encoder residual (rad)", mean, text,
                    {"kind": "binned", **binned(t, r), "xlabel": "time (s)", "ylabel": "mean encoder residual (rad)"})
