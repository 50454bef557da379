"""The workbench's identification loop: compare -> diagnose -> add effects -> refit -> accept on held-out data.

    model = nominal chain
    repeat (until nothing is significant, or at most ``max_rounds`` rounds):
        diagnose(model)                          ranked (effect, joint) candidates
        strategy "single":  for the top candidates (at most ``tries``): refit all added effects + the
                            candidate jointly (training split); keep the first one accepted
        strategy "grouped": for the top effects (at most ``tries`` names): add the effect on every joint
                            where it is significant, refit jointly, drop members fitted at their null;
                            of the groups accepted keep the one with the largest margin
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
from dataclasses import dataclass, field

import numpy as np

from legged_tendon.actuator.effects import EffectError, EffectInstance, get_effect
from legged_tendon.sysid.compare import CompareResult, compare_prediction
from legged_tendon.sysid.diagnose import Diagnosis, affected_columns, diagnose, profile_test, quick_fit, score_test
from legged_tendon.sysid.generate import joint_index
from legged_tendon.sysid.metrics import fit_percent, information_criteria
from legged_tendon.sysid.model import Model, Objective, usable_columns
from legged_tendon.sysid.problem import Problem
from legged_tendon.sysid.refit import FitResult, refit
from legged_tendon.sysid.replay import prediction_of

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

    @property
    def held_rms(self) -> float:
        """Held-out RMS of the weighted residual (1 = noise floor when the noise scales are right)."""
        return math.sqrt(self.rss_held / self.n_held)


def evaluate_step(model: Model, label: str, fit: FitResult | None = None) -> LadderStep:
    """Ladder numbers of a model."""
    data = model.data
    cols = usable_columns(data)
    out = {c: v[None] for c, v in model.outputs().items()}
    tr, he = Objective(data, data.train, cols), Objective(data, data.held, cols)
    rss_t, rss_h = float(tr.rss(out)[0]), float(he.rss(out)[0])
    k = sum(len(i.effect.params) for i in model.instances)
    aic, bic = information_criteria(rss_t, tr.size, k)
    pred = model.outputs()
    fits = {c: fit_percent(data.measured[c][data.held], pred[c][data.held]) for c in data.measured}
    return LadderStep(label, model.instances, k, rss_t, rss_h, tr.size, he.size, fits, aic, bic, fit=fit)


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


def margin(step: LadderStep, current: LadderStep) -> float:
    """Held-out RSS reduction beyond the acceptance threshold (``ACCEPT_PER_PARAM`` per added parameter)."""
    return current.rss_held - step.rss_held - ACCEPT_PER_PARAM * (step.k - current.k)


def _try_group(nominal: Model, model: Model, group: list, names: Sequence[str], grouped: bool
               ) -> tuple[Model, FitResult] | None:
    """Refit ``model``'s effects plus the candidates of ``group``; grouped: drop members fitted at their null."""
    n0 = len(model.instances)
    with np.errstate(over="ignore", invalid="ignore"):  # interval checks of tried, unidentified groups
        fit = refit(nominal, list(model.instances) + [c.instance() for c in group], eiv=0 if grouped else 2)
        if grouped:
            keep = [i for i in fit.instances[n0:] if not at_null(fit, i, names)]
            if not keep:
                return None
            if len(keep) < len(group):
                fit = refit(nominal, list(fit.instances[:n0]) + keep, eiv=0)
    return model.with_instances(fit.instances), fit


def run_loop(model: Model, *, strategy: str = "single", max_rounds: int | None = None, tries: int = 3,
             alpha: float = 0.01, effects: Sequence[str] | None = None,
             progress: Callable[[str], None] | None = None, max_effects: int | None = None) -> LoopResult:
    """Compare, diagnose, add, refit and accept on held-out data until nothing is missing.

    Args:
        model: the start (usually the nominal chain on a prepared log).
        strategy: "single" (one (effect, joint) per round) or "grouped" (one effect on every significant
            joint per round), see the module doc.
        max_rounds: most rounds (None: until nothing is significant; ``max_effects`` is an alias).
        tries: candidates ("single") or effect names ("grouped") tried per round.
        alpha: family-wise error rate of the diagnosis.
        effects: effect names to test (default: every registered effect).
        progress: optional callable(str).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy: expected one of {STRATEGIES}, got {strategy!r}")
    limit = max_rounds if max_rounds is not None else max_effects
    if limit is not None and limit < 1 or tries < 1:
        raise ValueError(f"max_rounds and tries must be >= 1, got {limit}, {tries}")
    say = progress or (lambda s: None)
    t0 = time.time()
    names = model.data.joint_names
    grouped = strategy == "grouped"
    nominal = model.with_instances(())
    initial = compare_prediction(prediction_of(model))
    current = evaluate_step(model, "nominal" if not model.instances else "start")
    ladder = [current]
    iterations: list[Iteration] = []
    rounds = limit if limit is not None else SAFETY_ROUNDS
    reason = (f"reached the maximum of {limit} rounds" if limit is not None
              else f"reached the safety limit of {SAFETY_ROUNDS} rounds")
    done = 0
    for it in range(rounds):
        say(f"diagnosing (round {it + 1}): {len(model.instances)} effect(s) in the model")
        diag = diagnose(model, effects=effects, alpha=alpha, progress=say)
        iteration = Iteration(diag)
        iterations.append(iteration)
        done = it + 1
        sig = diag.significant
        if not sig:
            reason = "no significant candidate effect left"
            break
        if grouped:
            order = list(dict.fromkeys(c.name for c in sig))[:tries]
            cands = [(f"+ {n}@" + ",".join(names[c.joint] for c in sig if c.name == n), [c for c in sig if c.name == n])
                     for n in order]
        else:
            cands = [(f"+ {c.label}", [c]) for c in sig[:tries]]
        best: tuple[Model, LadderStep] | None = None
        for label, group in cands:
            say(f"refitting with {label[2:]} (+{sum(len(c.effect.params) for c in group)} parameters)")
            tried = _try_group(nominal, model, group, names, grouped)
            if tried is None:
                continue
            new, fit = tried
            step = evaluate_step(new, label, fit)
            step.d_aic, step.d_bic = step.aic - current.aic, step.bic - current.bic
            step.accepted = False
            ladder.append(step)
            iteration.tried.append(step)
            ok = accepts(step, current)
            say(f"  held-out RSS {current.rss_held:.4g} -> {step.rss_held:.4g} ({'passes' if ok else 'fails'})")
            if ok and (best is None or margin(step, current) > margin(best[1], current)):
                best = (new, step)
                if not grouped:
                    break
        if best is None:
            reason = "no candidate improved the held-out error"
            break
        model, current = best
        current.accepted = True
        iteration.accepted = current
    fit = None
    if model.instances:
        fit = refit(nominal, list(model.instances))
        model = model.with_instances(fit.instances)
    final = compare_prediction(prediction_of(model))
    return LoopResult(initial, final, model, ladder, iterations, reason, fit, done, limit, time.time() - t0)


def trusted_instances(fit: FitResult | None, names: Sequence[str]) -> tuple[list[EffectInstance], list[str]]:
    """The fitted instances worth simulating: a parameter fitted *at a physical bound other than its null*
    is not identified (the data push it there; its interval reaches the bound) and is set to its null; an
    instance left at its null is dropped. Returns (instances, one note per change)."""
    if fit is None:
        return [], []
    out, notes = [], []
    for inst in fit.instances:
        theta = np.array(inst.theta, dtype=np.float64)
        label = inst.label(names)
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
