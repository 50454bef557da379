"""Which physical effect is missing? Signature tests per (effect, joint), ranked, with alarms.

For every registered effect and every column it applies to:

1. **Affected columns.** The output columns that change when the effect is switched on (a probe
   value inside its bounds); only they enter the test.
2. **Screening test** on the training split:
   * ``screen = "score"`` (smooth at the null): the Lagrange-multiplier (score) test. The Jacobian J
     of the weighted residuals w.r.t. the effect's parameters at the null gives the residual sum of
     squares one bounded Gauss-Newton step would remove, gain = ||r||^2 - min_{d in bounds} ||r + J d||^2;
     the statistic gain / s^2 (s^2 = residual variance after that step) is chi^2(p) under "effect
     absent". Parameters that are not identified at the null (``nuisance``: a Stribeck velocity, a
     pretension) are profiled over a grid and the p-value is Bonferroni-corrected for the grid; the
     grid of a discrete one (the cogging period) is every integer in its bounds.
   * ``screen = "profile"`` (not differentiable at the null: saturation limits, backlash): the
     likelihood is profiled over a grid of the parameter from the null to its far bound; the best
     gain is tested as chi^2(1), Bonferroni-corrected for the grid.
3. **Multiple testing.** Holm-Bonferroni over all (effect, joint) tests (family-wise error alpha).
4. **Ranking.** Each significant candidate gets a short bounded least-squares fit from its
   screening estimate; candidates are ranked by the fitted reduction of the residual sum of squares
   minus a BIC penalty (p ln N), which prefers the simpler of two nested effects that explain the
   same residual (Coulomb before Stribeck) and separates effects that agree to first order (delay
   and lag).
5. **Evidence.** The effect's own signature test (correlation with sign(qd), event-locked residual
   at reversals, residual-command cross-correlation, (omega, tau) plane ...) and its plot.
6. **Alarm** ("something is still missing"): Ljung-Box whiteness per column and the largest
   residual-input cross-correlation (inputs: command, q, qd, sign(qd), motor velocity of the same
   joint), Holm-corrected over columns. Both are computed after prewhitening with an AR(2) noise model
   fitted to the column's residual (residual and inputs through the same filter): real sensors'
   noise is coloured, so a correct model's residual is coloured but its innovations are white and
   uncorrelated with the inputs, while a missing effect stays correlated with them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats
from scipy.optimize import least_squares, lsq_linear

from legged_tendon.actuator.effects import Effect, EffectInstance, effect_names, get_effect
from legged_tendon.sysid.evidence import ResidualView
from legged_tendon.sysid.metrics import ar_fit, holm, holm_adjusted, ljung_box, max_cross_correlation, prewhiten
from legged_tendon.sysid.model import Model, Objective, usable_columns
from legged_tendon.sysid.problem import FD_STEP as FD
from legged_tendon.sysid.problem import Problem
from legged_tendon.sysid.signatures import Evidence, signature

NUISANCE_GRID = 8
PROFILE_GRID = 16
QUICK_FIT_NFEV = 25


@dataclass
class Candidate:
    """One (effect, joint) test.

    Attributes:
        effect, joint: the effect and its column.
        label: "effect@joint".
        columns: affected (channel, column) pairs.
        stat, df, grid: screening statistic, its degrees of freedom and the grid size it was
            maximised over.
        pvalue, p_adjusted: screening p-value (grid-corrected) and Holm-adjusted p-value.
        significant: rejected by Holm at alpha.
        theta0: parameters at the screening optimum.
        gain: fitted reduction of the weighted RSS (in noise-variance units; 0 if not fitted).
        rss0: weighted RSS of the affected columns before.
        reduction: gain / rss0 (share of the affected columns' residual the effect removes).
        score: ranking key (gain - p ln N).
        theta: quick-fit parameters.
        evidence: the signature test (top candidates only).
    """

    effect: Effect
    joint: int
    label: str
    columns: list[tuple[str, int]]
    stat: float = 0.0
    df: int = 1
    grid: int = 1
    pvalue: float = 1.0
    p_adjusted: float = 1.0
    significant: bool = False
    theta0: np.ndarray | None = None
    gain: float = 0.0
    rss0: float = 0.0
    reduction: float = 0.0
    score: float = -math.inf
    theta: np.ndarray | None = None
    evidence: Evidence | None = None

    @property
    def name(self) -> str:
        return self.effect.name

    def instance(self) -> EffectInstance:
        """The candidate as an effect instance at its quick-fit (or screening) parameters."""
        th = self.theta if self.theta is not None else self.theta0
        return EffectInstance(self.effect, self.joint, self.effect.null() if th is None else th)


@dataclass
class Alarm:
    """Whiteness / cross-correlation check of one residual column."""

    channel: str
    joint: str
    lb_stat: float
    lb_p: float
    xcorr: float
    xcorr_input: str
    xcorr_lag: int
    xcorr_p: float
    flagged: bool = False


@dataclass
class Diagnosis:
    """Result of :func:`diagnose`.

    Attributes:
        candidates: all tests, ranked (significant ones first, by score).
        alarms: one per usable residual column.
        alpha: family-wise error rate used.
        n_residuals: size of the training objective (N of the BIC penalty).
        rss: weighted RSS of the model on the training split.
    """

    candidates: list[Candidate]
    alarms: list[Alarm]
    alpha: float
    n_residuals: int
    rss: float
    joint_names: tuple[str, ...] = field(default_factory=tuple)

    @property
    def significant(self) -> list[Candidate]:
        return [c for c in self.candidates if c.significant]

    @property
    def flagged_alarms(self) -> list[Alarm]:
        return [a for a in self.alarms if a.flagged]

    @property
    def top(self) -> Candidate | None:
        s = self.significant
        return s[0] if s else None

    def format_text(self, top: int = 10) -> str:
        lines = [(f"{'rank':>4s}  {'effect@joint':42s} {'stat':>10s} {'p(Holm)':>9s} {'removed':>10s} "
                  f"{'score':>10s}  parameters")]
        shown = self.candidates[:top]
        for i, c in enumerate(shown):
            th = c.theta if c.theta is not None else c.theta0
            par = ", ".join(f"{k}={v:.4g}" for k, v in c.effect.to_dict(th).items()) if th is not None else ""
            mark = "*" if c.significant else " "
            removed, score = candidate_cells(c)
            lines.append(f"{i + 1:4d}{mark} {c.label:42s} {c.stat:10.1f} {c.p_adjusted:9.2g} "
                         f"{removed:>10s} {score:>10s}  {par}")
        n_sig = len(self.significant)
        note = f"; {NOT_SIGNIFICANT}: not significant (not fitted)" if any(not c.significant for c in shown) else ""
        lines.append(f"{n_sig} of {len(self.candidates)} (effect, joint) tests significant at family-wise "
                     f"alpha = {self.alpha:g} (Holm){note}")
        alarm = self.alarm_text()
        lines.append(f"ALARM: {alarm}" if alarm else "no alarm: residuals white and uncorrelated with the inputs")
        return "\n".join(lines)

    def alarm_text(self) -> str:
        """What flagged the residual columns (one line, without the "ALARM: " prefix; "" without an alarm): how many
        columns each test flagged, and the worst column's triggering test with its value, p-value and the threshold
        it passed (the column's p, x2 for its two tests, Holm-adjusted over the columns, <= alpha)."""
        fl = self.flagged_alarms
        if not fl:
            return ""
        col_p = np.minimum([2.0 * min(a.lb_p, a.xcorr_p) for a in self.alarms], 1.0)  # as residual_alarms tests it
        adj = {id(a): float(p) for a, p in zip(self.alarms, holm_adjusted(col_p))}
        n_lb = sum(1 for a in fl if a.lb_p <= a.xcorr_p)  # flagged by the smaller of its two p-values
        worst = min(fl, key=lambda a: min(a.lb_p, a.xcorr_p))
        lb = f"Ljung-Box Q = {worst.lb_stat:.1f}, p = {worst.lb_p:.2g}"
        xc = (f"cross-correlation with {worst.xcorr_input} = {worst.xcorr:+.2f} at lag {worst.xcorr_lag}, "
              f"p = {worst.xcorr_p:.2g}")
        trigger, other = (lb, xc) if worst.lb_p <= worst.xcorr_p else (xc, lb)
        return (f"{len(fl)} of {len(self.alarms)} residual column(s) flagged ({len(fl) - n_lb} correlated with an "
                f"input, {n_lb} not white); worst {worst.channel}[{worst.joint}]: {trigger} (x 2 tests, Holm-adjusted "
                f"over {len(self.alarms)} columns: {adj[id(worst)]:.2g} <= alpha = {self.alpha:g}); other test: {other}")


NOT_SIGNIFICANT = "n.s."


def candidate_cells(c: Candidate) -> tuple[str, str]:
    """(residual removed, score) of a candidate as the text and HTML tables print them: the quick fit's share of
    the affected columns' residual ("99.3 %") and its score; "n.s." for a candidate that is not significant and
    "not fitted" for a significant one beyond ``max_fits`` (neither has a quick fit)."""
    if not c.significant:
        return NOT_SIGNIFICANT, NOT_SIGNIFICANT
    if c.theta is None or not math.isfinite(c.score):
        return "not fitted", "not fitted"
    return f"{100 * c.reduction:.1f} %", f"{c.score:.1f}"


def _probe(effect: Effect) -> np.ndarray:
    """A parameter vector clearly away from the null (inside the bounds), to find affected columns."""
    vec = effect.null().copy()
    for i, p in enumerate(effect.params):
        if p.nuisance:
            continue
        lo, hi = p.gen[-1]
        vec[i] = 0.5 * (lo + hi)
    return vec


def affected_columns(model: Model, effect: Effect, joint: int, cols: Sequence[tuple[str, int]]) -> list[tuple[str, int]]:
    """Usable columns whose prediction changes when the effect is on (at a probe value)."""
    inst = EffectInstance(effect, joint, effect.null())
    out = model.predict_with([inst], [_probe(effect)[None, :]], C=1)
    base = model.outputs()
    changed = []
    for c, j in cols:
        d = out[c][0, :, j] - base[c][:, j]
        if np.any(np.abs(d[model.data.train]) > 0.0):
            changed.append((c, j))
    return changed


def score_test(prob: Problem, effect: Effect) -> tuple[float, int, int, np.ndarray]:
    """(statistic, df, grid size, best theta) of the bounded score test (profiled over nuisance)."""
    nuis = [i for i, p in enumerate(effect.params) if p.nuisance or p.discrete]  # profiled over a grid
    ident = [i for i, p in enumerate(effect.params) if not (p.nuisance or p.discrete)]
    x_null = prob.to_x(effect.null())
    if nuis:
        grids = []
        for i in nuis:
            p = effect.params[i]
            if p.discrete:  # every admissible integer (for a period: the residual's periodogram)
                grids.append(p.grid())
                continue
            lo = max(p.lower, min(g[0] for g in p.gen) * 0.5)
            hi = min(p.upper, max(g[1] for g in p.gen) * 1.5)
            g = np.geomspace(max(lo, 1e-9), hi, NUISANCE_GRID) if lo > 0 else np.linspace(lo, hi, NUISANCE_GRID)
            grids.append(np.clip(g, p.lower, p.upper))
        mesh = np.array(np.meshgrid(*grids, indexing="ij")).reshape(len(nuis), -1).T
    else:
        mesh = np.zeros((1, 0))
    r0 = prob.fun(x_null)
    rss0 = float(r0 @ r0)
    n = r0.size
    rows = []
    for g in mesh:
        x = x_null.copy()
        x[nuis] = prob.to_x(_with(effect.null(), nuis, g))[nuis]
        for i in ident:
            xi = x.copy()
            xi[i] += FD if x[i] + FD <= prob.hi[i] else -FD
            rows.append(xi)
    R = prob.evaluate(np.array(rows))
    best = (0.0, x_null.copy())
    k = 0
    for g in mesh:
        x = x_null.copy()
        x[nuis] = prob.to_x(_with(effect.null(), nuis, g))[nuis]
        J = np.empty((n, len(ident)))
        for col, i in enumerate(ident):
            h = FD if x[i] + FD <= prob.hi[i] else -FD
            J[:, col] = (R[k] - r0) / h
            k += 1
        if not np.any(J):
            continue
        sol = lsq_linear(J, -r0, bounds=(prob.lo[ident] - x[ident], prob.hi[ident] - x[ident]))
        res = r0 + J @ sol.x
        gain = rss0 - float(res @ res)
        if gain > best[0]:
            xb = x.copy()
            xb[ident] += sol.x
            best = (gain, xb)
    gain, xb = best
    s2 = max((rss0 - gain) / max(n - len(effect.params), 1), 1e-300)
    return gain / s2, len(ident), mesh.shape[0], prob.to_theta(xb)


def _with(vec: np.ndarray, idx: list[int], vals: np.ndarray) -> np.ndarray:
    out = vec.copy()
    out[idx] = vals
    return out


def profile_test(prob: Problem, effect: Effect) -> tuple[float, int, int, np.ndarray]:
    """(statistic, df, grid size, best theta) of the profile-likelihood screening."""
    i = effect.param_names().index(effect.profile_param)
    p = effect.params[i]
    far = p.lower if abs(p.lower - p.null) > abs(p.upper - p.null) else p.upper
    frac = np.geomspace(2e-3, 1.0, PROFILE_GRID)
    vals = np.clip(p.null + (far - p.null) * frac, p.lower, p.upper)  # float rounding never leaves the bounds
    X = np.repeat(prob.to_x(effect.null())[None, :], PROFILE_GRID, axis=0)
    X[:, i] = (vals - prob.null[i]) / prob.scale[i]
    r0 = prob.fun(prob.to_x(effect.null()))
    rss0 = float(r0 @ r0)
    R = prob.evaluate(X)
    rss = np.einsum("ck,ck->c", R, R)
    b = int(np.argmin(rss))
    gain = max(rss0 - float(rss[b]), 0.0)
    s2 = max(float(rss[b]) / max(r0.size - 1, 1), 1e-300)
    return gain / s2, 1, PROFILE_GRID, prob.to_theta(X[b])


def quick_fit(prob: Problem, theta0: np.ndarray) -> np.ndarray:
    # start strictly inside the bounds: from a start on a bound the step-size test stops at once
    # (only the free entries move: a discrete parameter stays at the grid value the screening chose)
    idx, embed = prob.free_part(prob.to_x(theta0))
    lo, hi = prob.lo[idx], prob.hi[idx]
    margin = np.minimum(0.01, 0.25 * (hi - lo))
    z0 = np.clip(prob.to_x(theta0)[idx], lo + margin, hi - margin)
    x = embed(z0)
    if idx.size:
        try:
            sol = least_squares(lambda z: prob.fun(embed(z)), z0, jac=lambda z: prob.jac(embed(z))[:, idx],
                                bounds=(lo, hi), max_nfev=QUICK_FIT_NFEV, method="trf", x_scale=1.0)
            x = embed(sol.x)
        except ValueError:
            pass
    if prob.cost(x) > prob.cost(prob.to_x(theta0)):
        x = prob.to_x(theta0)
    return prob.to_theta(x)


def candidates_for(model: Model, effects: Sequence[str] | None = None) -> list[tuple[Effect, int]]:
    """(effect, column) pairs to test: every applicable pair not already in the model."""
    have = {(inst.name, inst.joint) for inst in model.instances}
    out = []
    for name in effects or effect_names():
        eff = get_effect(name)
        for j in range(model.data.inputs.D):
            if (name, j) not in have and eff.applicable(model.data.inputs, j):
                out.append((eff, j))
    return out


def diagnose(model: Model, *, effects: Sequence[str] | None = None, alpha: float = 0.01, max_fits: int = 12,
             evidence_top: int = 5, progress=None) -> Diagnosis:
    """Test every candidate effect on the model's residuals (training split) and rank them.

    Args:
        model: the current model (its data must have noise scales set).
        effects: effect names to test (default: all registered).
        alpha: family-wise error rate of the Holm correction.
        max_fits: quick fits for at most this many significant candidates (by screening statistic).
        evidence_top: signature tests for this many top-ranked candidates.
        progress: optional callable(str) for progress messages.
    """
    if not 0 < alpha < 1:
        raise ValueError(f"alpha: expected 0 < alpha < 1, got {alpha}")
    data = model.data
    cols = usable_columns(data)
    full = Objective(data, data.train, cols)
    base_out = model.outputs()
    rss_full = float(full.rss({c: v[None] for c, v in base_out.items()})[0])
    N = full.size
    cands: list[Candidate] = []
    pairs = candidates_for(model, effects)
    for k, (eff, j) in enumerate(pairs):
        cc = affected_columns(model, eff, j, cols)
        cand = Candidate(eff, j, f"{eff.name}@{data.joint_names[j]}", cc)
        cands.append(cand)
        if not cc:
            continue
        obj = Objective(data, data.train, cc)
        prob = Problem(model, [EffectInstance(eff, j, eff.null())], obj)
        r0 = prob.fun(prob.to_x(eff.null()))
        cand.rss0 = float(r0 @ r0)
        if eff.screen == "profile":
            cand.stat, cand.df, cand.grid, cand.theta0 = profile_test(prob, eff)
        else:
            cand.stat, cand.df, cand.grid, cand.theta0 = score_test(prob, eff)
        cand.pvalue = min(1.0, float(stats.chi2.sf(cand.stat, cand.df)) * cand.grid)
        if progress and (k + 1) % 20 == 0:
            progress(f"screened {k + 1}/{len(pairs)} (effect, joint) pairs")
    p = np.array([c.pvalue for c in cands])
    rej = holm(p, alpha)
    adj = holm_adjusted(p)
    for c, r, a in zip(cands, rej, adj):
        c.significant, c.p_adjusted = bool(r), float(a)
    sig = sorted([c for c in cands if c.significant], key=lambda c: -c.stat)
    for c in sig[:max_fits]:
        obj = Objective(data, data.train, c.columns)
        prob = Problem(model, [EffectInstance(c.effect, c.joint, c.theta0)], obj)
        c.theta = quick_fit(prob, c.theta0)
        r = prob.fun(prob.to_x(c.theta))
        c.gain = max(c.rss0 - float(r @ r), 0.0)
        c.reduction = c.gain / c.rss0 if c.rss0 > 0 else 0.0
        c.score = c.gain - len(c.effect.params) * math.log(N)
    ranked = sorted(cands, key=lambda c: (not c.significant, -c.score, -c.stat))
    view = ResidualView(data.inputs, model.signals, model.residual(), data.sigma, data.train)
    for c in ranked[:evidence_top]:
        if c.significant:
            c.evidence = signature(c.effect.name, view, c.joint)
    alarms = residual_alarms(model, alpha)
    return Diagnosis(ranked, alarms, alpha, N, rss_full, data.joint_names)


def residual_alarms(model: Model, alpha: float = 0.01, lags: int = 20, maxlag: int = 10) -> list[Alarm]:
    """Ljung-Box and residual-input cross-correlation per usable column (valid samples), Holm-corrected."""
    data = model.data
    res = model.residual()
    inp = data.inputs
    m = data.valid
    n = int(m.sum())
    out = []
    for c, j in usable_columns(data):
        a = ar_fit(res[c][m, j])
        r = prewhiten(res[c][m, j], a)
        n = r.shape[0]
        q, p_lb = ljung_box(r, lags)
        best = (0.0, "", 0)
        for name, u in (("tau_cmd", inp.tau_cmd[m, j]), ("q", inp.q[m, j]), ("qd", inp.qd[m, j]),
                        ("sign(qd)", np.sign(inp.qd[m, j])), ("w_m", inp.w_m[m, j])):
            u = prewhiten(u, a)
            if np.std(u) == 0:
                continue
            rho, lag = max_cross_correlation(r, u, maxlag)
            if abs(rho) > abs(best[0]):
                best = (rho, name, lag)
        n_tests = 5 * (2 * maxlag + 1)
        p_x = min(1.0, 2.0 * float(stats.norm.sf(abs(best[0]) * math.sqrt(n))) * n_tests)
        out.append(Alarm(c, data.joint_names[j], q, p_lb, best[0], best[1], best[2], p_x))
    if out:
        p = np.array([min(a.lb_p, a.xcorr_p) * 2 for a in out])
        for a, f in zip(out, holm(np.minimum(p, 1.0), alpha)):
            a.flagged = bool(f)
    return out
