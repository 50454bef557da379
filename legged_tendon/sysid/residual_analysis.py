"""What does a residual depend on? Tests that do not need the effect library.

For every usable (channel, column) residual of a model, and every candidate regressor, a flexible
function of the regressor is fitted on the training split and judged on the held-out split:

    joint angle q, motor angle theta_m = (A^T q)_i (harmonics n = 1..24 per revolution: a periodogram
    in the motor angle), joint velocity (signed, its sign, its magnitude), acceleration, the motor
    command u and the applied torque, the contact phase, time (drift), the heat put into the motor
    (the integral of u^2), the command's recent past (u[t-1..t-5]: dynamics), and the other joints of
    the leg through the coupling (their motor torques and angles).

Fits: quantile-binned means (12 bins) for a scalar regressor, a sine/cosine regression for an angle
harmonic, least squares for a lag vector, class means for the contact phase. The *explained share*
of a regressor is ``1 - SSE_held(fit) / SSE_held(training mean)``: chance fits explain nothing on held-out
data, so a share above ``min_share`` (default 10 %) names what the residual depends on. The best two
regressors of a column are combined additively (backfitting) into its *structured residual*, the part
the adequacy check compares a library effect's held-out gain with. When a regressor of another quantity
explains as much as the best one (time and the heat put into a motor rise together under a steady
excitation), the finding names both and what excitation would tell them apart. A finding whose fitted
component is smaller than the sensor's rounding noise in that column (``ReplayData.resolution``: the logged
values' quantisation step / sqrt 12) is listed apart (``below_resolution``), not as something left to explain.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from legged_tendon.sysid.model import Model, usable_columns

UNITS = {"tau_m": "N*m", "tau_j": "N*m", "enc_err": "rad"}
BINS = 12
MAX_HARMONIC = 24
LAGS = 5


@dataclass(frozen=True)
class Finding:
    """One regressor's held-out explanation of one residual column.

    Attributes:
        channel, joint, col: the residual column.
        regressor: what it depends on, e.g. "motor angle" or "joint angle of right_knee_pitch".
        key: a short machine name ("motor_angle", "q", "qd", "time", "heat", ...).
        detail: e.g. "6 per revolution" for an angle harmonic.
        explained: share of the held-out residual variance the fit explains (0..1).
        amplitude: standard deviation of the fitted component on the held-out samples (channel units).
        plot: {"x", "y", "xlabel", "ylabel"} (residual against the regressor, binned) for the report.
        rivals: regressors of other quantities that explain as much (within TIE_SHARE) on this log, as
            (description, share, what would tell them apart): the log cannot say which of them it is.
    """

    channel: str
    joint: str
    col: int
    regressor: str
    key: str
    detail: str
    explained: float
    amplitude: float
    plot: dict[str, Any] = field(default_factory=dict)
    rivals: tuple[tuple[str, float, str], ...] = ()

    @property
    def text(self) -> str:
        if self.key in ("motor_angle", "joint_angle_harmonic"):
            what = f"is periodic in {self.regressor}, {self.detail}"
        else:
            what = f"depends on {self.regressor}" + (f" ({self.detail})" if self.detail else "")
        out = (f"{self.channel} residual of {self.joint} {what}, {self.amplitude:.3g} {UNITS.get(self.channel, '')}, "
               f"explains {100 * self.explained:.0f} % of the held-out residual")
        for desc, share, apart in self.rivals:
            out += (f"; or on {desc} ({100 * share:.0f} %): the two move together in this log, {apart}")
        return out


# Regressors that describe one quantity (a rival must be another quantity), and what tells two apart.
QUANTITY = {"q": "joint angle", "joint_angle_harmonic": "joint angle", "qd": "velocity", "sign_qd": "velocity",
            "abs_qd": "velocity", "command": "command", "torque": "command", "lagged_command": "command",
            "heat_x_command": "command", "time": "time", "heat": "heat"}
APART = {frozenset({"time", "heat"}): "a pause with the motor unloaded (time passes, no heat) tells them apart"}
APART_DEFAULT = "an excitation that changes one without the other tells them apart"
TIE_SHARE = 0.03  # rivals: within 3 % of the best share (relative), 2 percentage points at least


def _rivals(rows: list[Finding]) -> tuple[tuple[str, float, str], ...]:
    """The rivals of rows[0] (rows sorted best first): the best regressor of each other quantity that explains
    as much as it within the tie margin."""
    best = rows[0]
    group = lambda f: QUANTITY.get(f.key, f.key)
    seen, out = {group(best)}, []
    tol = max(0.02, TIE_SHARE * best.explained)
    for f in rows[1:]:
        if f.explained < best.explained - tol:
            break
        if group(f) in seen:
            continue
        seen.add(group(f))
        out.append((f.regressor, f.explained, APART.get(frozenset({best.key, f.key}), APART_DEFAULT)))
    return tuple(out)


@dataclass
class ResidualAnalysis:
    """All findings of :func:`analyse`.

    Attributes:
        findings: the significant findings (share >= min_share), best first.
        by_column: (channel, col) -> every regressor tested, best first.
        structured: (channel, col) -> held-out share explained by the best two regressors together.
        min_share: the threshold used.
        below_resolution: findings above min_share whose amplitude is below the sensors' rounding noise in
            that column (``ReplayData.resolution``): structure the sensor cannot resolve, not counted as left
            to explain.
    """

    findings: list[Finding]
    by_column: dict[tuple[str, int], list[Finding]]
    structured: dict[tuple[str, int], float]
    min_share: float
    below_resolution: list[Finding] = field(default_factory=list)

    def best(self, channel: str, col: int) -> Finding | None:
        rows = self.by_column.get((channel, col), [])
        return rows[0] if rows else None

    def format_text(self, top: int = 8) -> str:
        if not self.findings:
            out = f"no residual column depends on a tested regressor (threshold {100 * self.min_share:.0f} % held-out)"
        else:
            out = "\n".join(f.text for f in self.findings[:top])
        if self.below_resolution:
            out += "\n" + "; ".join(f"{f.channel} of {f.joint} on {f.regressor} ({f.amplitude:.3g} "
                                    f"{UNITS.get(f.channel, '')})" for f in self.below_resolution[:3])
            out += (f" {'is' if len(self.below_resolution) == 1 else 'are'} below the sensor's rounding noise "
                    "(quantisation step / sqrt 12): not counted")
        return out


def _held_share(y_tr: np.ndarray, y_he: np.ndarray, f_he: np.ndarray, mean_tr: float) -> tuple[float, float]:
    sse0 = float(np.sum((y_he - mean_tr) ** 2))
    if sse0 <= 0:
        return 0.0, 0.0
    sse = float(np.sum((y_he - f_he) ** 2))
    return 1.0 - sse / sse0, float(np.std(f_he - mean_tr))


def binned_fit(x_tr: np.ndarray, y_tr: np.ndarray, x_he: np.ndarray, bins: int = BINS) -> tuple[np.ndarray, dict]:
    """Quantile-binned means of y over x (training), evaluated at x_he; plot data of the bin curve."""
    edges = np.unique(np.quantile(x_tr, np.linspace(0, 1, bins + 1)))
    if edges.size < 3:
        m = float(np.mean(y_tr))
        return np.full(x_he.shape, m), {"x": np.array([float(np.mean(x_tr))]), "y": np.array([m])}
    idx_tr = np.clip(np.searchsorted(edges, x_tr, side="right") - 1, 0, edges.size - 2)
    means = np.array([y_tr[idx_tr == k].mean() if np.any(idx_tr == k) else np.nan for k in range(edges.size - 1)])
    means = np.where(np.isfinite(means), means, float(np.mean(y_tr)))
    idx_he = np.clip(np.searchsorted(edges, x_he, side="right") - 1, 0, edges.size - 2)
    centres = 0.5 * (edges[:-1] + edges[1:])
    return means[idx_he], {"x": centres, "y": means}


def harmonic_fit(a_tr: np.ndarray, y_tr: np.ndarray, a_he: np.ndarray, n: int) -> np.ndarray:
    X = lambda a: np.column_stack([np.sin(n * a), np.cos(n * a), np.ones_like(a)])
    coef = np.linalg.lstsq(X(a_tr), y_tr, rcond=None)[0]
    return X(a_he) @ coef


def linear_fit(X_tr: np.ndarray, y_tr: np.ndarray, X_he: np.ndarray) -> np.ndarray:
    A = lambda X: np.column_stack([X, np.ones(X.shape[0])])
    coef = np.linalg.lstsq(A(X_tr), y_tr, rcond=None)[0]
    return A(X_he) @ coef


def _regressors(model: Model, col: int) -> tuple[dict[str, tuple[str, str, np.ndarray]], dict[str, list[str]]]:
    """(key -> (description, kind, values (T,) or (T, k)), key -> names of a multi-column regressor's columns)
    for column ``col`` (a joint, or motor ``col``)."""
    inp = model.data.inputs
    sig = model.signals
    name = inp.joint_names[col]
    leg, i = inp.leg_of(col)
    base = leg * inp.M
    ql = inp.q[:, base:base + inp.M]
    theta_m = ql @ inp.A[:, i]
    u = sig.u[0, :, col]
    qd = inp.qd[:, col]
    T = inp.T
    t = np.arange(T) * inp.dt
    heat = np.cumsum(u**2) * inp.dt
    lagged = np.column_stack([np.r_[np.repeat(inp.tau_cmd[0, col], k), inp.tau_cmd[:-k, col]] for k in range(1, LAGS + 1)])
    out = {"q": (f"the joint angle of {name}", "binned", inp.q[:, col]),
           "motor_angle": (f"the motor angle of {name}", "harmonic", theta_m),
           "joint_angle_harmonic": (f"the joint angle of {name}", "harmonic_fine", inp.q[:, col]),
           "qd": (f"the joint velocity of {name}", "binned", qd),
           "sign_qd": (f"the direction of motion of {name}", "binned", np.tanh(qd / 0.05)),
           "abs_qd": (f"the joint speed of {name}", "binned", np.abs(qd)),
           "qdd": (f"the joint acceleration of {name}", "binned", np.gradient(qd, inp.dt)),
           "command": (f"the motor command of {name}", "binned", u),
           "torque": (f"the applied motor torque of {name}", "binned", sig.tau_m[0, :, col]),
           "time": ("the time since the log's start (drift)", "linear", np.column_stack([t, t**2])),
           "heat": (f"the heat put into motor {name} (integral of u^2)", "linear", np.column_stack([heat, heat**2])),
           "heat_x_command": (f"the command of {name} times its accumulated heat", "linear", (u * heat)[:, None]),
           "lagged_command": (f"the past commands of {name} (u[t-1..t-{LAGS}])", "linear", lagged),
           "phase": ("the contact phase", "classes", np.asarray(model.data.phases))}
    others = [base + m for m in range(inp.M) if base + m != col]
    out["coupled_torques"] = ("the other motors' torques in the leg", "linear", sig.tau_m[0][:, others])
    out["coupled_angles"] = ("the other joints' angles in the leg", "linear", inp.q[:, others])
    return out, {"coupled_torques": [inp.joint_names[k] for k in others],
                 "coupled_angles": [inp.joint_names[k] for k in others]}


def _fit_one(kind: str, x: np.ndarray, y: np.ndarray, tr: np.ndarray, he: np.ndarray
             ) -> tuple[float, float, str, dict, np.ndarray]:
    """(explained share, amplitude, detail, plot, fitted values on all samples) of one regressor."""
    mean_tr = float(np.mean(y[tr]))
    if kind == "binned":
        if np.std(x[tr]) == 0:
            return 0.0, 0.0, "", {}, np.full(y.shape, mean_tr)
        f_all, plot = binned_fit(x[tr], y[tr], x)
        share, amp = _held_share(y[tr], y[he], f_all[he], mean_tr)
        return share, amp, "", plot, f_all
    if kind in ("harmonic", "harmonic_fine"):
        best = (-np.inf, 0.0, "", {}, np.full(y.shape, mean_tr))
        ns = range(1, MAX_HARMONIC + 1) if kind == "harmonic" else [2 * np.pi / p for p in np.geomspace(0.2, 3.0, 24)]
        for n in ns:
            f_all = harmonic_fit(x[tr], y[tr], x, n)
            share, amp = _held_share(y[tr], y[he], f_all[he], mean_tr)
            if share > best[0]:
                detail = f"{int(n)} per revolution" if kind == "harmonic" else f"period {2 * np.pi / n:.2g} rad"
                phase = np.mod(n * x, 2 * np.pi)
                _, plot = binned_fit(phase[tr], y[tr], phase[he], bins=16)
                best = (share, amp, detail, plot, f_all)
        return best
    if kind == "linear":
        X = x if x.ndim == 2 else x[:, None]
        if not np.any(np.std(X[tr], axis=0) > 0):
            return 0.0, 0.0, "", {}, np.full(y.shape, mean_tr)
        A = np.column_stack([X, np.ones(X.shape[0])])
        coef = np.linalg.lstsq(A[tr], y[tr], rcond=None)[0]
        f_all = A @ coef
        share, amp = _held_share(y[tr], y[he], f_all[he], mean_tr)
        contrib = np.abs(coef[:-1]) * np.std(X[tr], axis=0)  # which column carries the fit
        return share, amp, str(int(np.argmax(contrib))), {}, f_all
    if kind == "classes":
        labels = np.unique(x)
        f_all = np.full(y.shape, mean_tr)
        for lab in labels:
            m = x == lab
            if np.any(m & tr):
                f_all[m] = float(np.mean(y[m & tr]))
        share, amp = _held_share(y[tr], y[he], f_all[he], mean_tr)
        return share, amp, "", {"labels": [str(v) for v in labels]}, f_all
    raise ValueError(f"unknown regressor kind {kind!r}")


def analyse(model: Model, *, min_share: float = 0.10, columns: list[tuple[str, int]] | None = None) -> ResidualAnalysis:
    """Test every usable residual column of ``model`` against every candidate regressor (see module doc)."""
    if not 0 < min_share < 1:
        raise ValueError(f"min_share: expected 0 < share < 1, got {min_share}")
    data = model.data
    res = model.residual()
    tr, he = data.train, data.held
    by_col: dict[tuple[str, int], list[Finding]] = {}
    structured: dict[tuple[str, int], float] = {}
    findings: list[Finding] = []
    below: list[Finding] = []
    for ch, col in (columns if columns is not None else usable_columns(data)):
        y = res[ch][:, col]
        ok = np.isfinite(y) & data.valid
        trm, hem = tr & ok, he & ok
        if trm.sum() < 20 or hem.sum() < 20:
            continue
        rows, fits = [], {}
        regs, colnames = _regressors(model, col)
        for key, (desc, kind, x) in regs.items():
            share, amp, detail, plot, f_all = _fit_one(kind, x, y, trm, hem)
            if kind == "linear":
                detail = f"mostly {colnames[key][int(detail)]}" if key in colnames and detail else ""
            if share > 0:
                plot = {**plot, "xlabel": desc, "ylabel": f"mean residual {ch} ({UNITS.get(ch, '')})"}
            rows.append(Finding(ch, data.joint_names[col], col, desc, key, detail, max(share, 0.0), amp, plot))
            fits[key] = f_all
        rows.sort(key=lambda f: -f.explained)
        if rows and rows[0].explained >= min_share:
            rows[0] = replace(rows[0], rivals=_rivals(rows))
        by_col[(ch, col)] = rows
        structured[(ch, col)] = _additive_share(y, trm, hem, [fits[f.key] for f in rows[:2]])
        if rows and rows[0].explained >= min_share:
            floor = float(data.resolution[ch][col]) if ch in data.resolution else 0.0
            (findings if rows[0].amplitude >= floor else below).append(rows[0])
    findings.sort(key=lambda f: -f.explained)
    return ResidualAnalysis(findings, by_col, structured, min_share, below)


def _additive_share(y: np.ndarray, tr: np.ndarray, he: np.ndarray, fits: list[np.ndarray]) -> float:
    """Held-out share of an additive model of the given component fits (one backfitting pass: each
    component refitted, as a scaled copy, to what the others leave)."""
    if not fits:
        return 0.0
    mean_tr = float(np.mean(y[tr]))
    comps = [f - mean_tr for f in fits]
    w = np.zeros(len(comps))
    for _ in range(3):
        for k, c in enumerate(comps):
            rest = y - mean_tr - sum(w[j] * comps[j] for j in range(len(comps)) if j != k)
            den = float(np.sum(c[tr] ** 2))
            w[k] = float(np.sum(c[tr] * rest[tr]) / den) if den > 0 else 0.0
    f = mean_tr + sum(w[k] * comps[k] for k in range(len(comps)))
    share, _ = _held_share(y[tr], y[he], f[he], mean_tr)
    return max(share, 0.0)
