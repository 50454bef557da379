"""Fit effect parameters: robust least squares, derivative-free fallback, intervals and warnings.

* **Start.** The given parameters; for non-smooth effects also a grid over their profile parameter
  (the best point is kept), since a gradient at a saturation limit that never bites is zero.
* **Fit.** ``scipy.optimize.least_squares`` (trust-region reflective, bounds, robust ``soft_l1`` loss
  with f_scale = 3 noise units: quadratic for ordinary residuals, linear for outliers) on the
  weighted residuals of the training split, with a vectorised forward-difference Jacobian. For
  effects that are not smooth in their parameters (``screen == "profile"``: saturation limits,
  backlash) and whenever least squares stops without converging, a bounded Nelder-Mead search on the
  same robust cost follows, polished by a second least-squares run; the better result is kept.
* **Intervals.** 95 % intervals from the Jacobian at the optimum, those of the M-estimate of the fit's
  own loss: H = J^T diag(w) J and the score residual psi = rho'(z) r (``loss_weights``; for the
  default soft_l1, a residual beyond F_SCALE noise units counts less in both). The covariance is the
  heteroscedasticity- and autocorrelation-consistent sandwich H^-1 S H^-1 (S = Newey-West sum of the
  per-sample score outer products J_k psi_k with a Bartlett window), which stays honest when the
  residuals are not white; ``ci="iid"`` gives Huber's s_psi^2 H^-1 J^T J H^-1 ("linear": s^2 (J^T J)^-1).
  **Check:** the fit's cost (``loss_cost``) is evaluated at the two ends of each interval along the
  interval's own direction (the other parameters moved with it). Where it differs from the quadratic
  prediction by more than a factor 2, the end points are replaced by the points along that direction
  where the cost reaches the predicted value (likelihood-ratio interval) and the parameter is marked.
* **Input errors.** The effects see estimated joint states, not true ones (errors in variables):
  refits on replicates with the encoder noise doubled (SIMEX) and with the state estimator's
  window halved bound the bias this causes; each interval is widened by that bound
  (``input_noise_bias``).
* **Warnings.** A parameter at (or within 1e-4 of) a bound; |correlation| > 0.95 between two
  parameters; condition number of the normalised J^T J above 1e8 (an unidentifiable direction, with
  the parameters that span it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import OptimizeResult, least_squares, minimize

from legged_tendon.actuator.effects import EffectInstance
from legged_tendon.sysid.data import perturbed
from legged_tendon.sysid.model import Model, Objective, usable_columns
from legged_tendon.sysid.problem import Problem

Z95 = 1.959963984540054
F_SCALE = 3.0
CORR_WARN = 0.95
COND_WARN = 1e8


@dataclass
class ParamEstimate:
    """One fitted parameter.

    Attributes:
        label: "effect@joint".
        param: parameter name; unit: its unit.
        value: estimate; stderr: standard error; ci: 95 % interval (lo, hi).
        bounds: physical bounds.
        ci_method: "jacobian (HAC)", "jacobian (iid)" or "likelihood ratio" (+ "input-error bound"); "held ..." for a
            parameter the fit holds (an integer design parameter: ci = (value, value), stderr 0).
        at_bound: the estimate sits on a bound.
        eiv_bias: bound on the bias from errors in the estimated joint states (added to both interval ends).
    """

    label: str
    param: str
    unit: str
    value: float
    stderr: float
    ci: tuple[float, float]
    bounds: tuple[float, float]
    ci_method: str
    at_bound: bool = False
    eiv_bias: float = 0.0

    @property
    def name(self) -> str:
        return f"{self.label}.{self.param}"

    def contains(self, value: float) -> bool:
        return self.ci[0] <= value <= self.ci[1]


@dataclass
class FitResult:
    """Result of :func:`refit`.

    Attributes:
        instances: the fitted effect instances.
        estimates: per-parameter estimates with intervals.
        cov: covariance of the parameters (physical units), (P, P).
        corr: correlation matrix, (P, P).
        condition: condition number of the normalised J^T J.
        warnings: one sentence each.
        method: how the optimum was found.
        cost: robust cost at the optimum; rss: plain weighted RSS (training split, fitted columns).
        n: residuals in the fit; nfev: model evaluations.
    """

    instances: list[EffectInstance]
    estimates: list[ParamEstimate]
    cov: np.ndarray
    corr: np.ndarray
    condition: float
    warnings: list[str]
    method: str
    cost: float
    rss: float
    n: int
    nfev: int
    columns: list[tuple[str, int]] = field(default_factory=list)

    def estimate(self, label: str, param: str) -> ParamEstimate:
        for e in self.estimates:
            if e.label == label and e.param == param:
                return e
        raise KeyError(f"no estimate {label}.{param}")

    def format_text(self) -> str:
        lines = [f"fit: {self.method}, {self.nfev} model evaluations, condition {self.condition:.3g}"]
        for e in self.estimates:
            flag = " (at bound)" if e.at_bound else ""
            lines.append(f"  {e.name:52s} {e.value:12.5g} {e.unit:10s} 95% CI [{e.ci[0]:.5g}, {e.ci[1]:.5g}] "
                         f"({e.ci_method}){flag}")
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


def loss_cost(r: np.ndarray, loss: str) -> float:
    """The fit's cost sum C^2 rho(r^2 / C^2) of weighted residuals ``r`` (C = F_SCALE; "linear": r @ r)."""
    z = (np.asarray(r) / F_SCALE) ** 2
    if loss == "linear":
        rho = z
    elif loss == "soft_l1":
        rho = 2.0 * (np.sqrt(1.0 + z) - 1.0)
    elif loss == "huber":
        rho = np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0)
    elif loss == "cauchy":
        rho = np.log1p(z)
    else:
        raise ValueError(f"loss: unknown {loss!r}")
    return float(F_SCALE**2 * np.sum(rho))


def loss_weights(r: np.ndarray, loss: str) -> tuple[np.ndarray, np.ndarray]:
    """(psi, w) of the fit's loss at residuals ``r``: the score residual psi = rho'(z) r (half the cost's
    gradient is J^T psi) and the Gauss-Newton curvature weight w = rho'(z) + 2 z rho''(z) >= 0 (half the
    cost's Hessian is J^T diag(w) J); z = (r / C)^2. "linear": (r, 1)."""
    r = np.asarray(r, dtype=float)
    z = (r / F_SCALE) ** 2
    if loss == "linear":
        return r, np.ones_like(r)
    if loss == "soft_l1":
        return r / np.sqrt(1.0 + z), (1.0 + z) ** -1.5
    if loss == "huber":
        inner = z <= 1.0
        return np.where(inner, r, F_SCALE * np.sign(r)), inner.astype(float)
    if loss == "cauchy":
        return r / (1.0 + z), np.maximum((1.0 - z) / (1.0 + z) ** 2, 0.0)
    raise ValueError(f"loss: unknown {loss!r}")


def _robust(r: np.ndarray) -> float:
    """The default fit cost (soft_l1), by which fits and derivative-free searches are compared."""
    return loss_cost(r, "soft_l1")


INWARD = 0.01  # start at least this far inside the bounds (normalised units: 1 % of a typical value)


def _lsq(prob: Problem, x0: np.ndarray, loss: str, max_nfev: int):
    # a start on a bound (an effect's null is often one) lets the step-size test stop at once
    # only the free entries move (a discrete or fixed one stays at its start value)
    idx, embed = prob.free_part(x0)
    lo, hi = prob.lo[idx], prob.hi[idx]
    margin = np.minimum(INWARD, 0.25 * (hi - lo))
    z0 = np.clip(x0[idx], lo + margin, hi - margin)
    if idx.size == 0:
        return OptimizeResult(x=embed(z0), status=1, nfev=0)
    sol = least_squares(lambda z: prob.fun(embed(z)), z0, jac=lambda z: prob.jac(embed(z))[:, idx], bounds=(lo, hi),
                        loss=loss, f_scale=F_SCALE, method="trf", x_scale=1.0, max_nfev=max_nfev, xtol=1e-10,
                        ftol=1e-10, gtol=1e-10)
    sol.x = embed(sol.x)
    return sol


def _nelder_mead(prob: Problem, x0: np.ndarray, maxiter: int) -> np.ndarray:
    idx, embed = prob.free_part(x0)
    if idx.size == 0:
        return x0.copy()
    lo, hi = prob.lo[idx], prob.hi[idx]
    z0 = x0[idx]
    step = np.minimum(0.2 * np.maximum(np.abs(z0), 0.5), 0.25 * (hi - lo))
    simplex = np.vstack([z0] + [np.clip(z0 + np.eye(z0.size)[i] * step[i], lo, hi) for i in range(z0.size)])
    res = minimize(lambda z: _robust(prob.fun(embed(np.clip(z, lo, hi)))), z0, method="Nelder-Mead",
                   bounds=list(zip(lo, hi)),
                   options={"initial_simplex": simplex, "maxiter": maxiter, "xatol": 1e-7, "fatol": 1e-6})
    return embed(np.clip(res.x, lo, hi))


PROFILE_GRID = 24


def _profile_start(prob: Problem, x0: np.ndarray, skip: int = 0) -> np.ndarray:
    """Improve the start of non-smooth effects by a grid over their profile parameter (others fixed); the
    first ``skip`` instances keep their start."""
    x = x0.copy()
    k = 0
    for n, inst in enumerate(prob.free):
        eff = inst.effect
        if eff.screen == "profile" and n >= skip:
            i = k + eff.param_names().index(eff.profile_param)
            grid = np.linspace(prob.lo[i], prob.hi[i], PROFILE_GRID)
            X = np.repeat(x[None, :], PROFILE_GRID + 1, axis=0)
            X[1:, i] = grid
            R = prob.evaluate(X)
            costs = [_robust(row) for row in R]
            x = X[int(np.argmin(costs))].copy()
        k += len(eff.params)
    return x


def andrews_lags(g: np.ndarray) -> int:
    """Andrews' (1991) automatic Bartlett bandwidth from AR(1) fits of the score series g (n, P):
    L = 1.1447 (alpha n)^(1/3), alpha = sum 4 rho^2 s^4 / ((1 - rho)^6 (1 + rho)^2) / sum s^4 / (1 - rho)^4.
    Strongly autocorrelated scores (a residual structured over whole motions) get a long window."""
    n = g.shape[0]
    num = den = 0.0
    for k in range(g.shape[1]):
        x = g[:, k] - g[:, k].mean()
        v = float(x[:-1] @ x[:-1])
        if v <= 0:
            continue
        rho = float(np.clip((x[1:] @ x[:-1]) / v, -0.97, 0.97))
        s2 = float(np.mean((x[1:] - rho * x[:-1]) ** 2))
        num += 4.0 * rho**2 * s2**2 / ((1 - rho) ** 6 * (1 + rho) ** 2)
        den += s2**2 / (1 - rho) ** 4
    if den <= 0:
        return 0
    return int(min(math.ceil(1.1447 * (num / den * n) ** (1.0 / 3.0)), n // 4))


def newey_west(J: np.ndarray, r: np.ndarray, n_samples: int, lags: int | None = None) -> np.ndarray:
    """Newey-West estimate of the covariance S of the score J^T r, residuals ordered (column, sample).

    Args:
        J: (N, P) Jacobian; r: (N,) residuals; N = columns * n_samples.
        lags: Bartlett window length (default: Andrews' automatic bandwidth, :func:`andrews_lags`, at
            least floor(4 (n/100)^(2/9))).
    """
    P = J.shape[1]
    g = (J * r[:, None]).reshape(-1, n_samples, P).sum(axis=0)  # (n, P) score per sample
    L = max(math.floor(4.0 * (n_samples / 100.0) ** (2.0 / 9.0)), andrews_lags(g)) if lags is None else lags
    S = g.T @ g
    for lag in range(1, min(L, n_samples - 1) + 1):
        w = 1.0 - lag / (L + 1.0)
        G = g[lag:].T @ g[:-lag]
        S += w * (G + G.T)
    return S


def input_noise_bias(base: Model, fitted: Sequence[EffectInstance], cols: Sequence[tuple[str, int]], loss: str,
                     replicates: int = 2, seed: int = 0) -> np.ndarray:
    """Bound on the bias that errors in the estimated joint states cause, per parameter (>= 0).

    Two sensitivity analyses of the errors in variables, summed:

    * noise (SIMEX): each replicate adds Gaussian noise of the estimated encoder noise level to the
      logged joint positions (and velocities), re-estimates the states and refits from the estimate;
      with the noise variance doubled, the mean shift of the estimates approximates the bias of the
      original fit (linear SIMEX extrapolation);
    * smoothing: one refit with the offline state estimator's window halved (its smoothing bias
      roughly divides by 2^4), whose shift bounds the bias of the smoothing (only for
      ``velocity="offline"``).
    """
    rng = np.random.default_rng(seed)
    theta_hat = np.concatenate([inst.theta for inst in fitted])

    def refit_on(data_b) -> np.ndarray:
        base_b = Model(data_b, base.instances)
        prob_b = Problem(base_b, fitted, Objective(data_b, data_b.train, cols))
        return prob_b.to_theta(_lsq(prob_b, prob_b.x0, loss, 60).x)

    noise = np.mean([refit_on(perturbed(base.data, rng)) for _ in range(replicates)], axis=0) - theta_hat
    smooth = np.zeros_like(theta_hat)
    if base.data.config.velocity == "offline":
        smooth = refit_on(perturbed(base.data, rng, scale=0.0, window=0.5)) - theta_hat
    return np.abs(noise) + np.abs(smooth)


def refit(base: Model, instances: Sequence[EffectInstance], *, loss: str = "soft_l1", ci: str = "hac",
          max_nfev: int = 200, columns: Sequence[tuple[str, int]] | None = None, eiv: int = 2,
          warm: int = 0) -> FitResult:
    """Fit the parameters of ``instances`` (jointly) on top of ``base`` on the training split.

    Args:
        base: the fixed part of the model (usually the nominal chain: ``Model(data)``).
        instances: effects to fit, their current ``theta`` is the starting point.
        loss: least-squares loss ("soft_l1", "huber" or "linear").
        ci: "hac" (default) or "iid" covariance.
        max_nfev: least-squares iteration budget.
        columns: residual columns to fit (default: every usable column).
        eiv: SIMEX replicates for the input-error bias bound (0: off).
        warm: the first ``warm`` instances start from a fit of this log (an accepted model's): their non-smooth
            parameters get no start grid (the derivative-free search still runs: least squares alone stalls at
            a delay's kinks, which lie on whole samples).
    """
    if loss not in ("soft_l1", "huber", "linear", "cauchy"):
        raise ValueError(f"loss: expected soft_l1, huber, linear or cauchy, got {loss!r}")
    if ci not in ("hac", "iid"):
        raise ValueError(f"ci: expected 'hac' or 'iid', got {ci!r}")
    if not instances:
        raise ValueError("refit: no effect instances to fit")
    data = base.data
    cols = list(columns) if columns is not None else usable_columns(data)
    obj = Objective(data, data.train, cols)
    prob = Problem(base, instances, obj)
    x_start = _profile_start(prob, np.clip(prob.x0, prob.lo, prob.hi), skip=warm)
    sol = _lsq(prob, x_start, loss, max_nfev)
    x, method = sol.x, f"least_squares ({loss})"
    nonsmooth = any(inst.effect.screen == "profile" for inst in instances)
    if nonsmooth or sol.status == 0:
        xn = _nelder_mead(prob, x, maxiter=200 * prob.size)
        sol2 = _lsq(prob, xn, loss, max_nfev)
        if _robust(prob.fun(sol2.x)) < _robust(prob.fun(x)) - 1e-9:
            x, method = sol2.x, f"Nelder-Mead + least_squares ({loss})"
        else:
            method += " (Nelder-Mead check: no better point)"
    r = prob.fun(x)
    J = prob.jac(x)
    est, cov, corr, cond, warns = _intervals(prob, x, r, J, ci, loss)
    fitted = prob.instances(x)
    if eiv and base.data.q_meas is not None:
        bias = input_noise_bias(base, fitted, cols, loss, replicates=eiv)
        theta = prob.to_theta(x)
        for e, b, t in zip(est, bias, theta):
            e.eiv_bias = float(b)
            if b > 0:
                e.ci = (max(e.bounds[0], e.ci[0] - b), min(e.bounds[1], e.ci[1] + b))
                e.ci_method += " + input-error bound"
    return FitResult(fitted, est, cov, corr, cond, warns, method, _robust(r), float(r @ r), r.size,
                     prob.evaluations, cols)


def _intervals(prob: Problem, x: np.ndarray, r: np.ndarray, J: np.ndarray, ci: str, loss: str = "linear"):
    """Intervals of the M-estimate of ``loss``: H = J^T diag(w) J (half the cost's Hessian), the score
    residual psi in place of r (``loss_weights``; "linear": the least-squares formulas), and the
    likelihood-ratio check on the same cost the fit minimised."""
    P = x.size
    N = r.size
    psi, w = loss_weights(r, loss)
    H = J.T @ (J * w[:, None])
    warns: list[str] = []
    cond = float(np.linalg.cond(H)) if P else 1.0
    Hinv = np.linalg.pinv(H)
    s2 = float(psi @ psi) / max(N - P, 1)
    cov_iid = s2 * Hinv @ (J.T @ J) @ Hinv  # Huber's E psi^2 / (E psi')^2 (J^T J)^-1; "linear": s^2 (J^T J)^-1
    if ci == "hac":
        S = newey_west(J, psi, prob.obj.n)
        cov_x = Hinv @ S @ Hinv
        method = "jacobian (HAC)"
    else:
        cov_x = cov_iid
        method = "jacobian (iid)"
    # the sandwich can only be trusted if it is not smaller than the iid one in a direction where the
    # residual is plain noise: keep the larger variance per parameter (conservative)
    d = np.sqrt(np.maximum(np.maximum(np.diag(cov_x), np.diag(cov_iid)), 0.0))  # pinv: tiny negatives possible
    scale_fix = np.where(np.diag(cov_x) > 0, d / np.sqrt(np.maximum(np.diag(cov_x), 1e-300)), 1.0)
    cov_x = cov_x * scale_fix[:, None] * scale_fix[None, :]
    theta = prob.to_theta(x)
    cov = cov_x * prob.scale[:, None] * prob.scale[None, :]
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = cov / np.maximum(np.outer(sd, sd), 1e-300)
    np.fill_diagonal(corr, 1.0)
    ests = []
    lo_b, hi_b = prob.to_theta(prob.lo), prob.to_theta(prob.hi)
    labels = [inst.label(prob.base.data.joint_names) for inst in prob.free for _ in inst.effect.params]
    pnames = [p.name for inst in prob.free for p in inst.effect.params]
    cost0 = loss_cost(r, loss)
    units = [p.unit for inst in prob.free for p in inst.effect.params]
    for i in range(P):
        unit = units[i]
        if prob.fixed[i]:  # held at its value (an integer design parameter): no interval
            why = "held (an integer design parameter, chosen by the screening)" if prob.discrete[i] else "held fixed"
            ests.append(ParamEstimate(labels[i], pnames[i], unit, float(theta[i]), 0.0, (float(theta[i]),) * 2,
                                      (float(lo_b[i]), float(hi_b[i])), why, False))
            continue
        v = Z95 * cov_x[:, i] / max(math.sqrt(max(cov_x[i, i], 0.0)), 1e-300)
        lo, hi = theta[i] - Z95 * sd[i], theta[i] + Z95 * sd[i]
        m_i = method
        pred = float(v @ H @ v)
        if pred > 0 and np.isfinite(pred):
            X = np.array([x + v, x - v])
            R = prob.evaluate(X)
            act = np.array([loss_cost(row, loss) for row in R]) - cost0
            ratio = act / pred
            if np.any((ratio < 0.5) | (ratio > 2.0)):
                ends = _lr_ends(prob, x, v, pred, cost0, i, loss)
                lo, hi = min(ends), max(ends)
                lo, hi = min(lo, theta[i]), max(hi, theta[i])
                m_i = "likelihood ratio"
                warns.append(f"{labels[i]}.{pnames[i]}: cost is not quadratic over the Jacobian interval "
                             f"(ratio {ratio.min():.2f}..{ratio.max():.2f}); likelihood-ratio interval used")
        at_bound = bool(x[i] - prob.lo[i] < 1e-4 or prob.hi[i] - x[i] < 1e-4)
        if at_bound:
            side = "lower" if x[i] - prob.lo[i] < 1e-4 else "upper"
            warns.append(f"{labels[i]}.{pnames[i]} = {theta[i]:.4g} is at its {side} physical bound: the "
                         "effect may be absent or the bound too tight; its interval is one-sided")
        lo, hi = max(lo, lo_b[i]), min(hi, hi_b[i])
        ests.append(ParamEstimate(labels[i], pnames[i], unit, float(theta[i]), float(sd[i]), (float(lo), float(hi)),
                                  (float(lo_b[i]), float(hi_b[i])), m_i, at_bound))
    for i in range(P):
        for j in range(i + 1, P):
            if abs(corr[i, j]) > CORR_WARN:
                warns.append(f"{labels[i]}.{pnames[i]} and {labels[j]}.{pnames[j]} are strongly correlated "
                             f"(r = {corr[i, j]:+.3f}): the data hardly tell them apart")
    if cond > COND_WARN:
        _, V = np.linalg.eigh(H)
        vec = V[:, 0]
        top = np.argsort(-np.abs(vec))[:3]
        names = ", ".join(f"{labels[k]}.{pnames[k]}" for k in top if abs(vec[k]) > 0.1)
        warns.append(f"unidentifiable direction (condition number {cond:.2g}) spanned by {names}")
    return ests, cov, corr, cond, warns


def _lr_ends(prob: Problem, x: np.ndarray, v: np.ndarray, target: float, cost0: float, i: int,
             loss: str = "linear") -> tuple[float, float]:
    """Values of parameter i along x +- a v where the fit's cost (``loss_cost``) has risen by ``target``
    (grid + interpolation)."""
    alphas = np.concatenate([np.linspace(0.05, 1.0, 10), np.geomspace(1.2, 8.0, 10)])
    X = np.concatenate([x[None, :] + alphas[:, None] * v[None, :], x[None, :] - alphas[:, None] * v[None, :]])
    R = prob.evaluate(X)
    d = np.array([loss_cost(row, loss) for row in R]) - cost0
    out = []
    k = len(alphas)
    for sgn, dd in ((1.0, d[:k]), (-1.0, d[k:])):
        above = np.flatnonzero(dd >= target)
        if above.size == 0:
            a = alphas[-1]
        else:
            j = int(above[0])
            if j == 0:
                a = alphas[0] * target / max(dd[0], 1e-300)
            else:
                a = alphas[j - 1] + (alphas[j] - alphas[j - 1]) * (target - dd[j - 1]) / max(dd[j] - dd[j - 1], 1e-300)
        out.append(x + sgn * a * v)
    return tuple(float(prob.to_theta(np.clip(p, prob.lo, prob.hi))[i]) for p in out)  # type: ignore[return-value]
