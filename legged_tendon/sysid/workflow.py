"""The workbench's identification loop: compare -> diagnose -> add effects -> refit -> accept on held-out data.

    model = nominal chain
    repeat (until nothing is significant, or at most ``max_rounds`` rounds):
        diagnose(model)                          ranked (effect, joint) candidates
        strategy "single":  for the top candidates (at most ``tries``): refit all added effects + the
                            candidate jointly (training split); keep the first one accepted
        strategy "grouped": for the top effects (at most ``tries`` names): add the effect on every joint
                            where it is significant, refit jointly, drop members fitted at their null;
                            of the groups accepted keep the one with the largest margin
        either strategy:    an effect of the command path (delay, motor lag) significant at two joints
                            or more is also tried on every motor (every_motor: a latency of the whole bus)
        accepted = the held-out weighted RSS falls by more than 2 per added parameter
        stop when nothing is significant or no candidate is accepted

Every tried model becomes a step of the *model ladder* (held-out fit % per channel, AIC / BIC on the
training split, dAIC / dBIC against the previous accepted model, accepted or not). "grouped" finds a
plant with the same effect on many joints in fewer rounds (the closed loop uses it); "single" adds one
(effect, joint) per round. The final model is refitted with the full intervals.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.stats import norm

from legged_tendon.actuator.effects import EffectError, EffectInstance, get_effect
from legged_tendon.sysid.compare import CompareResult, compare_prediction
from legged_tendon.sysid.diagnose import Diagnosis, affected_columns, diagnose, profile_test, quick_fit, score_test
from legged_tendon.sysid.generate import joint_index
from legged_tendon.sysid.metrics import fit_percent, information_criteria
from legged_tendon.sysid.model import Model, Objective, estimate_sigma, usable_columns
from legged_tendon.sysid.problem import Problem
from legged_tendon.sysid.refit import FitResult, refit
from legged_tendon.sysid.replay import prediction_of
from legged_tendon.sysid.residual_analysis import UNITS, ResidualAnalysis, analyse

ACCEPT_PER_PARAM = 2.0


def start_for(model: Model, effect: str, joint: int) -> EffectInstance:
    """A starting point for fitting ``effect`` at ``joint`` on top of ``model`` (screening + short fit)."""
    eff = get_effect(effect)
    data = model.data
    if not eff.applicable(data.inputs, joint):
        raise EffectError(f"effect {effect!r} does not apply to joint {data.joint_names[joint]!r}")
    cols = affected_columns(model, eff, joint, usable_columns(data))
    if not cols:
        return EffectInstance(eff, joint, eff.null())
    prob = Problem(model, [EffectInstance(eff, joint, eff.null())], Objective(data, data.train, cols))
    test = profile_test if eff.screen == "profile" else score_test
    theta0 = test(prob, eff)[3]
    return EffectInstance(eff, joint, quick_fit(prob, theta0))


def fit_effect(model: Model, effect: str, joint: str | int) -> FitResult:
    """Add ``effect`` at ``joint`` to ``model`` and refit it together with the model's own effects."""
    j = joint_index(joint, model.data.joint_names)
    cand = start_for(model, effect, j)
    nominal = model.with_instances(())
    return refit(nominal, list(model.instances) + [cand])


@dataclass
class LadderStep:
    """One model of the ladder.

    Attributes:
        label: "nominal" or "+ effect@joint".
        instances: the model's effects (fitted).
        k: number of fitted parameters.
        rss_train, rss_held: weighted RSS (all usable columns) on the two splits.
        fit_held: channel -> held-out fit % (all joints stacked).
        aic, bic: information criteria on the training split; d_aic, d_bic: against the previous
            accepted step.
        accepted: kept in the model.
        fit: the refit that produced it (None for the nominal model).
    """

    label: str
    instances: tuple[EffectInstance, ...]
    k: int
    rss_train: float
    rss_held: float
    n_train: int
    n_held: int
    fit_held: dict[str, float]
    aic: float
    bic: float
    d_aic: float = 0.0
    d_bic: float = 0.0
    accepted: bool = True
    fit: FitResult | None = None
    structure_share: float | None = None
    note: str = ""

    @property
    def held_rms(self) -> float:
        """Held-out RMS of the weighted residual (1 = noise floor when the noise scales are right)."""
        return math.sqrt(self.rss_held / self.n_held)


def evaluate_step(model: Model, label: str, fit: FitResult | None = None) -> LadderStep:
    """Ladder numbers of a model."""
    data = model.data
    cols = usable_columns(data)
    out = {c: v[None] for c, v in model.outputs().items()}
    if not cols:
        raise ValueError(f"nothing to identify: no measured channel ({', '.join(data.measured)}) varies beyond the "
                         "model on the valid samples (constant signals, or a noise-free log of this very model): there "
                         "is no residual to explain")
    tr, he = Objective(data, data.train, cols), Objective(data, data.held, cols)
    rss_t, rss_h = float(tr.rss(out)[0]), float(he.rss(out)[0])
    k = sum(len(i.effect.params) for i in model.instances)
    aic, bic = information_criteria(rss_t, tr.size, k)
    pred = model.outputs()
    fits = {c: fit_percent(data.measured[c][data.held], pred[c][data.held]) for c in data.measured}
    return LadderStep(label, model.instances, k, rss_t, rss_h, tr.size, he.size, fits, aic, bic, fit=fit)


NOISE_RESCALE = 0.9   # re-scale the noise when a column's estimate falls below this share of the one in use


def rescaled_noise(model: Model) -> Model | None:
    """The model on the same log with noise scales re-estimated from its own residual, or None if no
    column's estimate fell below ``NOISE_RESCALE`` times the scale in use.

    The scales start from the nominal chain's residual; a large, rough model error (a 20 ms delay in a
    50 Hz log) inflates the third-difference estimate. Once an effect has removed it, the residual shows
    the noise. Scales only ever fall (each is the minimum of the old and the new estimate), and a column
    without signal stays unused."""
    data = model.data
    new = estimate_sigma(data, model.residual())
    sigma, changed = {}, False
    for c, old in data.sigma.items():
        s = np.where(np.isfinite(old), np.minimum(old, new[c]), old)
        changed |= bool(np.any(np.isfinite(old) & (s < NOISE_RESCALE * old)))
        sigma[c] = s
    if not changed:
        return None
    return Model(replace(data, sigma=sigma), model.instances)


def _restated(ladder: list[LadderStep], nominal: Model) -> None:
    """Re-evaluate every ladder step under the final noise scales (in place; flags and notes kept)."""
    prev = None
    for i, st in enumerate(ladder):
        new = evaluate_step(nominal.with_instances(st.instances), st.label, st.fit)
        new.accepted, new.structure_share, new.note = st.accepted, st.structure_share, st.note
        if prev is not None:
            new.d_aic, new.d_bic = new.aic - prev.aic, new.bic - prev.bic
        ladder[i] = new
        if new.accepted:
            prev = new


def accepts(step: LadderStep, current: LadderStep) -> bool:
    """Whether a larger model is kept: its held-out weighted RSS must fall by more than
    ``ACCEPT_PER_PARAM`` noise variances per added parameter (chance alone lowers a training RSS by
    about one per parameter and raises a held-out one)."""
    return step.rss_held < current.rss_held - ACCEPT_PER_PARAM * (step.k - current.k)


@dataclass
class Iteration:
    """One round of the loop: the diagnosis and the candidates tried."""

    diagnosis: Diagnosis
    tried: list[LadderStep] = field(default_factory=list)
    accepted: LadderStep | None = None


@dataclass(frozen=True)
class Ambiguity:
    """Two explanations that fit a log equally well (neither is accepted nor exported).

    Attributes:
        labels: the two candidate labels ("+ effect@joint").
        gains: their held-out weighted RSS reductions.
        advice: what recording would tell them apart.
    """

    labels: tuple[str, str]
    gains: tuple[float, float]
    advice: str

    @property
    def text(self) -> str:
        a, b = (lbl[2:] for lbl in self.labels)
        return (f"{a} and {b} explain the data equally well (held-out gains {self.gains[0]:.4g} and {self.gains[1]:.4g}); "
                f"neither is accepted or exported. To tell them apart, record {self.advice}.")


@dataclass(frozen=True)
class Verdict:
    """What the loop concludes.

    Attributes:
        status: "done" (nothing left to explain), "unexplained" (structure left that no library effect
            explains), "ambiguous" (two explanations fit equally), "limit" (stopped by max_rounds).
        text: one paragraph for the report and the command line.
        unexplained: the residual findings left (sysid.residual_analysis.Finding).
        ambiguities: the unresolved pairs.
        unidentified: labels of fitted effects whose parameters cannot be told apart from another's (|corr| > 0.95;
            left out of the export).
    """

    status: str
    text: str
    unexplained: tuple = ()
    ambiguities: tuple = ()
    unidentified: tuple[str, ...] = ()


@dataclass
class LoopResult:
    """Result of :func:`run_loop`.

    Attributes:
        initial, final: compare results of the start and the final model.
        model: the final model (start + accepted effects).
        fit: the final refit with full intervals (None when nothing was added).
        ladder: every model tried.
        iterations: the rounds.
        stop_reason: why the rounds ended.
        rounds: rounds run; max_rounds: the limit (None: until nothing is significant).
        wall_s: seconds spent.
        verdict: the conclusion (:class:`Verdict`).
        analysis: the residual analysis of the final model (``sysid.residual_analysis``).
    """

    initial: CompareResult
    final: CompareResult
    model: Model
    ladder: list[LadderStep]
    iterations: list[Iteration]
    stop_reason: str
    fit: FitResult | None = None
    rounds: int = 0
    max_rounds: int | None = None
    wall_s: float = 0.0
    verdict: Verdict | None = None
    analysis: ResidualAnalysis | None = None

    @property
    def accepted(self) -> list[LadderStep]:
        return [s for s in self.ladder if s.accepted]

    @property
    def instances(self) -> tuple[EffectInstance, ...]:
        return self.model.instances


STRATEGIES = ("single", "grouped")
SAFETY_ROUNDS = 50  # "until nothing is significant" still stops here (each round adds at least one effect)


def at_null(fit: FitResult, inst: EffectInstance, names: Sequence[str]) -> bool:
    """Every (non-nuisance) parameter of ``inst`` fitted at its null value."""
    label = inst.label(names)
    for p in inst.effect.params:
        if p.nuisance:
            continue
        e = fit.estimate(label, p.name)
        if abs(e.value - p.null) > 1e-4 * p.scale:
            return False
    return True


def _beyond_null(fit: FitResult, inst: EffectInstance, names: Sequence[str], members: int) -> bool:
    """Some (non-nuisance) parameter of ``inst`` is away from its null value: its 95 % interval excludes the null,
    and so does a Bonferroni interval over the group's ``members`` (z = Phi^-1(1 - 0.025 / members))."""
    label = inst.label(names)
    z = float(norm.ppf(1.0 - 0.025 / max(members, 1)))
    for p in inst.effect.params:
        if p.nuisance or p.discrete:
            continue
        e = fit.estimate(label, p.name)
        if not e.contains(p.null) and abs(e.value - p.null) > z * e.stderr:
            return True
    return False


def margin(step: LadderStep, current: LadderStep) -> float:
    """Held-out RSS reduction beyond the acceptance threshold (``ACCEPT_PER_PARAM`` per added parameter)."""
    return current.rss_held - step.rss_held - ACCEPT_PER_PARAM * (step.k - current.k)


def _try_group(nominal: Model, model: Model, group: list, names: Sequence[str], grouped: bool,
               every: bool = False) -> tuple[Model, FitResult] | None:
    """Refit ``model``'s effects plus the candidates of ``group``; grouped: drop members fitted at their null;
    every (the effect on every motor): drop the members not away from their null (_beyond_null)."""
    n0 = len(model.instances)
    grouped = grouped or every
    with np.errstate(over="ignore", invalid="ignore"):  # interval checks of tried, unidentified groups
        fit = refit(nominal, list(model.instances) + [c.instance() for c in group], eiv=0 if grouped else 2, warm=n0)
        if grouped:
            drop = (lambda i: at_null(fit, i, names) or not _beyond_null(fit, i, names, len(group))) if every else (
                lambda i: at_null(fit, i, names))
            keep = [i for i in fit.instances[n0:] if not drop(i)]
            if not keep:
                return None
            if len(keep) < len(group):
                fit = refit(nominal, list(fit.instances[:n0]) + keep, eiv=0, warm=n0 + len(keep))
    return model.with_instances(fit.instances), fit


EVERY = "@every motor"
SHARED_STAGES = {"command"}  # effects of the command path (a delay or lag of the bus and the drivers' torque loop)


def every_motor(model: Model, sig: Sequence) -> tuple[str, list] | None:
    """The top significant motor effect on every motor that does not carry it yet, all from the top candidate's
    parameters (a latency of the bus, a torque loop that every driver shares): (label, candidates), or None when
    the top effect is not an effect of the command path (SHARED_STAGES: a motor's cogging or an encoder's offset
    is its own) or is significant at fewer than 2 joints. Members not away from their null (a Bonferroni interval
    over the group) are dropped after the fit (_try_group).

    On motors coupled by the tendons the effect on one motor alone can make the joint torques worse (their
    commands move together, and A mixes them), so it is never significant there although every motor has it;
    fitted on all of them at once it is."""
    top = sig[0]
    eff = top.effect
    if eff.index != "motor" or not set(eff.stages) <= SHARED_STAGES or sum(c.name == top.name for c in sig) < 2:
        return None
    have = {i.joint for i in model.instances if i.effect.name == top.name}
    cols = usable_columns(model.data)
    group = []
    for j in range(model.data.inputs.D):
        if j in have or not eff.applicable(model.data.inputs, j):
            continue
        touched = affected_columns(model, eff, j, cols)
        if touched:
            group.append(replace(top, joint=j, label=f"{top.name}@{model.data.joint_names[j]}", columns=touched))
    if {c.joint for c in group} <= {c.joint for c in sig if c.name == top.name}:
        return None  # every motor without it is significant already: the single candidates cover it
    return f"+ {top.name}{EVERY}", group


MIN_EFFECT_SHARE = 0.5   # a library effect must explain this share of the structured residual it touches
EQUAL_RSS = 0.02         # two explanations whose held-out RSS differ by less than this share (plus the noise's
                         # own fluctuation, 3 sqrt(2 n)) are ambiguous
MIN_UNSTRUCTURED_GAIN = 0.01  # an effect on columns without visible structure must remove this share of the
                              # model's held-out RSS
MAX_CORR = 0.95          # fitted parameters of two effects correlated beyond this are not identified


def held_ss(model: Model, cols: Sequence[tuple[str, int]]) -> dict[tuple[str, int], float]:
    """Held-out sum of squares of the residual about its training mean, per (channel, column)."""
    res = model.residual()
    d = model.data
    out = {}
    for ch, col in cols:
        y = res[ch][:, col]
        ok = d.valid & np.isfinite(y)
        tr, he = d.train & ok, d.held & ok
        m = float(np.mean(y[tr])) if tr.any() else 0.0
        out[(ch, col)] = float(np.sum((y[he] - m) ** 2))
    return out


def structure_share(model: Model, new: Model, cols: Sequence[tuple[str, int]], ra: ResidualAnalysis) -> float | None:
    """Share of the structured held-out residual of ``cols`` that ``new`` removes (None: those columns have
    no structure the residual analysis can see)."""
    cols = [c for c in cols if ra.structured.get(c, 0.0) >= ra.min_share]
    if not cols:
        return None
    ss0, ss1 = held_ss(model, cols), held_ss(new, cols)
    S = sum(ra.structured[c] * ss0[c] for c in cols)
    return sum(ss0[c] - ss1[c] for c in cols) / S if S > 0 else None


def _variants(a: list, b: list) -> bool:
    """Two candidate groups on the same joints at the same stages (e.g. Coulomb + viscous vs Stribeck), or one
    effect on some joints and on more of them (a single candidate and the effect on every motor)."""
    ja, jb = {c.joint for c in a}, {c.joint for c in b}
    names = {c.name for c in a} | {c.name for c in b}
    if len(names) == 1 and (ja <= jb or jb <= ja):
        return True
    sa, sb = set(a[0].effect.stages), set(b[0].effect.stages)
    return ja == jb and sa == sb and set(a[0].effect.channels) == set(b[0].effect.channels)


def _tied(x: float, y: float, n: int) -> bool:
    """Two held-out weighted RSS values over n samples that differ by less than EQUAL_RSS of the smaller plus
    three standard deviations of a chi-square's fluctuation (sqrt(2 n)): equally good fits."""
    return abs(x - y) <= EQUAL_RSS * min(x, y) + 3.0 * math.sqrt(2.0 * n)


def _equal_on_their_columns(a: tuple, b: tuple) -> bool:
    """Two passing candidates (model, step, group) explain the columns they change equally well: their held-out
    weighted RSS over the union of those columns differ by less than EQUAL_RSS of it plus the noise's own
    fluctuation. (The whole-log RSS also holds what neither explains, e.g. another joint's effect, which would
    make any two candidates look alike.)"""
    cols = sorted({col for c in a[2] + b[2] for col in c.columns} & set(usable_columns(a[0].data)))
    if not cols:
        return True
    ra, rb = (float(Objective(m.data, m.data.held, cols).rss({k: v[None] for k, v in m.outputs().items()})[0])
              for m in (a[0], b[0]))
    return _tied(ra, rb, Objective(a[0].data, a[0].data.held, cols).size)


def _competing(a: list, b: list) -> bool:
    """Two candidate groups that explain the same part of the residual: they change a common (channel, column).
    Groups on disjoint columns are complementary (both may be present), never a tie."""
    return bool({col for c in a for col in c.columns} & {col for c in b for col in c.columns})


def unidentified(fit: FitResult | None, names: Sequence[str]) -> list[tuple[str, str, float]]:
    """(label a, label b, corr) of parameters of two different effects correlated beyond MAX_CORR."""
    if fit is None or fit.corr.size == 0:
        return []
    owner = [e.label for e in fit.estimates]
    out = []
    P = len(owner)
    for i in range(P):
        for j in range(i + 1, P):
            c = float(fit.corr[i, j])
            if owner[i] != owner[j] and np.isfinite(c) and abs(c) > MAX_CORR:
                out.append((owner[i], owner[j], c))
    return out


def run_loop(model: Model, *, strategy: str = "single", max_rounds: int | None = None, tries: int = 3,
             alpha: float = 0.01, effects: Sequence[str] | None = None, min_effect_share: float = MIN_EFFECT_SHARE,
             progress: Callable[[str], None] | None = None, max_effects: int | None = None) -> LoopResult:
    """Compare, diagnose, add, refit and accept on held-out data until nothing is missing.

    A candidate is accepted when its held-out weighted RSS falls by more than ``ACCEPT_PER_PARAM`` per added
    parameter *and* it explains at least ``min_effect_share`` of the structured residual of the columns it
    touches (``sysid.residual_analysis``): a library effect that only nibbles at a residual the library
    cannot explain is not added. Two candidates on different joints or stages that change a common output
    column and whose remaining held-out RSS differ by less than ``EQUAL_RSS`` (plus the noise's own
    fluctuation) are ambiguous: neither is added, and their output columns are set aside for the rest of the
    loop (no candidate that changes one of them is tried again: it would only stand in for the unresolved
    explanation); the best passing candidate on other columns is accepted instead, and the loop goes on.
    Equal candidates on disjoint columns are complementary:
    the best is added and the other is tested again in the next round. The result's verdict says whether
    the model is done, what is left unexplained (and what it depends on), or what was ambiguous.

    Args:
        model: the start (usually the nominal chain on a prepared log).
        strategy: "single" (one (effect, joint) per round) or "grouped" (one effect on every significant
            joint per round), see the module doc.
        max_rounds: most rounds (None: until nothing is significant; ``max_effects`` is an alias).
        tries: candidates ("single") or effect names ("grouped") tried per round.
        alpha: family-wise error rate of the diagnosis.
        effects: effect names to test (default: every registered effect).
        min_effect_share: see above.
        progress: optional callable(str).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: expected one of {STRATEGIES}, got {strategy!r}")
    limit = max_rounds if max_rounds is not None else max_effects
    if limit is not None and limit < 1 or tries < 1:
        raise ValueError(f"max_rounds and tries must be >= 1, got {limit}, {tries}")
    if not 0 <= min_effect_share < 1:
        raise ValueError(f"min_effect_share: expected 0 <= share < 1, got {min_effect_share}")
    say = progress or (lambda s: None)
    t0 = time.time()
    names = model.data.joint_names
    grouped = strategy == "grouped"
    nominal = model.with_instances(())
    initial = compare_prediction(prediction_of(model))
    current = evaluate_step(model, "nominal" if not model.instances else "start")
    ladder = [current]
    ladder_data = model.data
    iterations: list[Iteration] = []
    ambiguities: list[Ambiguity] = []
    set_aside: set = set()  # (channel, column) pairs of tied candidates: no candidate that changes one is tried again
    rounds = limit if limit is not None else SAFETY_ROUNDS
    status = "limit"
    reason = (f"reached the maximum of {limit} rounds" if limit is not None
              else f"reached the safety limit of {SAFETY_ROUNDS} rounds")
    done = 0
    for it in range(rounds):
        say(f"diagnosing (round {it + 1}): {len(model.instances)} effect(s) in the model")
        diag = diagnose(model, effects=effects, alpha=alpha, progress=say)
        iteration = Iteration(diag)
        iterations.append(iteration)
        done = it + 1
        sig = [c for c in diag.significant if not set_aside.intersection(c.columns)]
        if not sig:
            reason, status = "no significant candidate effect left", "checked"
            break
        ra = analyse(model)
        if grouped:
            order = list(dict.fromkeys(c.name for c in sig))[:tries]
            cands = [(f"+ {n}@" + ",".join(names[c.joint] for c in sig if c.name == n), [c for c in sig if c.name == n])
                     for n in order]
        else:
            cands = [(f"+ {c.label}", [c]) for c in sig[:tries]]
        every = every_motor(model, sig)
        if every is not None:
            cands.append(every)
        passing: list[tuple[Model, LadderStep, list]] = []
        for label, group in cands:
            say(f"refitting with {label[2:]} (+{sum(len(c.effect.params) for c in group)} parameters)")
            tried = _try_group(nominal, model, group, names, grouped, every=label.endswith(EVERY))
            if tried is None:
                continue
            new, fit = tried
            if label.endswith(EVERY):  # the members kept after the fit: "every motor" only if it is all of them
                kept = new.instances[len(model.instances):]  # _try_group appends the kept members
                if len(kept) < new.data.inputs.D:
                    label = f"+ {group[0].name}@" + ",".join(names[i.joint] for i in kept)
            step = evaluate_step(new, label, fit)
            step.d_aic, step.d_bic = step.aic - current.aic, step.bic - current.bic
            step.accepted = False
            ladder.append(step)
            iteration.tried.append(step)
            ok = accepts(step, current)
            cols = sorted({col for c in group for col in c.columns})
            share = structure_share(model, new, cols, ra) if ok else None
            step.structure_share = share
            if ok and share is not None and share < min_effect_share:
                ok = False
                step.note = (f"explains only {100 * share:.0f} % of the structured residual of the columns it changes "
                             f"(needs {100 * min_effect_share:.0f} %)")
            elif ok and share is None and current.rss_held - step.rss_held < MIN_UNSTRUCTURED_GAIN * current.rss_held:
                ok = False
                step.note = (f"the columns it changes show no structure, and it removes only "
                             f"{100 * (current.rss_held - step.rss_held) / current.rss_held:.2g} % of the held-out RSS")
            say(f"  held-out RSS {current.rss_held:.4g} -> {step.rss_held:.4g} ({'passes' if ok else 'fails'}"
                + (f"; {step.note}" if step.note else "") + ")")
            if ok:
                passing.append((new, step, group))
        if not passing:
            reason, status = "no candidate improved the held-out error enough", "checked"
            break
        passing.sort(key=lambda p: -margin(p[1], current))
        best = passing[0]
        gain = lambda st: current.rss_held - st.rss_held
        rivals = [p for p in passing[1:] if _tied(p[1].rss_held, best[1].rss_held, p[1].n_held)]
        tie = next((p for p in rivals if not _variants(p[2], best[2]) and _competing(p[2], best[2])
                    and _equal_on_their_columns(best, p)), None)
        if tie is not None:  # neither is added; both are set aside, and a candidate elsewhere may still go in
            advice = (f"{best[2][0].effect.excitation} (for {best[2][0].effect.name}), and "
                      f"{tie[2][0].effect.excitation} (for {tie[2][0].effect.name})")
            ambiguities.append(Ambiguity((best[1].label, tie[1].label), (gain(best[1]), gain(tie[1])), advice))
            say(f"  ambiguous: {best[1].label[2:]} or {tie[1].label[2:]}: both set aside")
            tied = best[2] + tie[2]
            set_aside |= {col for c in tied for col in c.columns}
            rest = [p for p in passing if p is not best and p is not tie and not _competing(p[2], tied)]
            if not rest:
                continue
            best = rest[0]
            rivals = []
        variants = [p for p in rivals if _variants(p[2], best[2])]
        if variants:  # equally good variants of one explanation: the one with fewer parameters
            best = min([best] + variants, key=lambda p: (p[1].k, -margin(p[1], current)))
        model, current = best[0], best[1]
        current.accepted = True
        iteration.accepted = current
        sharper = rescaled_noise(model)
        if sharper is not None:
            say("  noise scales re-estimated from the accepted model's residual (smaller: later tests are sharper)")
            model, nominal = sharper, Model(sharper.data, ())
            step = evaluate_step(model, current.label, current.fit)
            step.accepted, step.structure_share, step.note = True, current.structure_share, current.note
            step.d_aic, step.d_bic = current.d_aic, current.d_bic
            ladder[ladder.index(current)] = step
            iteration.accepted = current = step
    if ambiguities and status == "checked":
        reason, status = (f"{reason}; ambiguous: " + "; ".join(f"{a.labels[0][2:]} or {a.labels[1][2:]}"
                                                               for a in ambiguities)), "ambiguous"
    fit = None
    if model.instances:
        fit = refit(nominal, list(model.instances), warm=len(model.instances))
        model = model.with_instances(fit.instances)
    if model.data is not ladder_data:
        _restated(ladder, Model(model.data, ()))
    final = compare_prediction(prediction_of(model))
    ra_final = analyse(model)
    verdict = _verdict(status, reason, ra_final, ambiguities, unidentified(fit, names), model)
    return LoopResult(initial, final, model, ladder, iterations, reason, fit, done, limit, time.time() - t0,
                      verdict, ra_final)


ADD_EFFECT_DOC = "docs/workbench.md, \"Adding your own effect\""


def _verdict(status: str, reason: str, ra: ResidualAnalysis, ambiguities: list[Ambiguity],
             unident: list[tuple[str, str, float]], model: Model) -> Verdict:
    added = ", ".join(i.label(model.data.joint_names) for i in model.instances) or "no effect"
    un = tuple(sorted({a for a, _, _ in unident} | {b for _, b, _ in unident}))
    parts = [f"Added: {added}."]
    if un:
        parts.append("Not identifiable (parameters of " + "; ".join(f"{a} and {b} correlate {c:+.2f}" for a, b, c in unident)
                     + "): left out of the export.")
    parts += [a.text for a in ambiguities]
    if status == "ambiguous":
        return Verdict("ambiguous", " ".join(parts), tuple(ra.findings), tuple(ambiguities), un)
    if ra.findings:
        sig = "; ".join(f.text for f in ra.findings[:3])
        parts.append(f"No library effect explains what is left: {sig}. Add an effect for it ({ADD_EFFECT_DOC}) and run "
                     "the loop again.")
        return Verdict("unexplained" if status != "limit" else "limit", " ".join(parts), tuple(ra.findings),
                       tuple(ambiguities), un)
    if status == "limit":
        parts.append(f"Stopped: {reason}.")
        return Verdict("limit", " ".join(parts), (), tuple(ambiguities), un)
    parts.append("Done: no residual column depends on a tested regressor beyond "
                 f"{100 * ra.min_share:.0f} % of its held-out variance, and no library effect is significant.")
    if ra.below_resolution:
        low = ra.below_resolution[0]
        parts.append(f"({len(ra.below_resolution)} finding(s) smaller than the sensor's rounding noise not counted, "
                     f"e.g. {low.channel} of {low.joint}: {low.amplitude:.2g} {UNITS.get(low.channel, '')}.)")
    return Verdict("done", " ".join(parts), (), tuple(ambiguities), un)


def trusted_instances(fit: FitResult | None, names: Sequence[str]) -> tuple[list[EffectInstance], list[str]]:
    """The fitted instances worth simulating: a parameter fitted *at a physical bound other than its null*
    is not identified (the data push it there; its interval reaches the bound) and is set to its null; an
    instance left at its null, or whose parameters correlate beyond MAX_CORR with another effect's, is
    dropped. Returns (instances, one note per change)."""
    if fit is None:
        return [], []
    out, notes = [], []
    unident = {lbl for a, b, _ in unidentified(fit, names) for lbl in (a, b)}
    for inst in fit.instances:
        theta = np.array(inst.theta, dtype=np.float64)
        label = inst.label(names)
        if label in unident:
            notes.append(f"{label}: its parameters cannot be told apart from another effect's (|corr| > {MAX_CORR}), "
                         "left out")
            continue
        for k, p in enumerate(inst.effect.params):
            e = fit.estimate(label, p.name)
            if e.at_bound and abs(e.value - p.null) > 1e-4 * p.scale:
                notes.append(f"{label}.{p.name} = {e.value:.4g} {p.unit} sits at its physical bound (not identified): "
                             f"set to its null {p.null:g}")
                theta[k] = p.null
        if np.array_equal(theta, inst.effect.null()):
            notes.append(f"{label}: nothing identified, left out")
            continue
        out.append(inst.with_theta(theta))
    return out, notes
