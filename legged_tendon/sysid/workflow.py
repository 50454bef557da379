"""The workbench loop: compare -> diagnose -> add the top effect -> refit -> accept on held-out data.

    model = nominal chain
    repeat (at most ``max_effects`` times):
        diagnose(model)                          ranked (effect, joint) candidates
        for the top candidates (at most ``tries``):
            refit all added effects + the candidate jointly (training split)
            accept if the held-out weighted RSS falls by more than 2 per added parameter
        stop when nothing is significant or no candidate is accepted

Every tried model becomes a step of the *model ladder* (held-out fit % per channel, AIC / BIC on the
training split, dAIC / dBIC against the previous accepted model, accepted or not).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from legged_tendon.sysid.compare import CompareResult, compare_prediction
from legged_tendon.sysid.diagnose import Diagnosis, affected_columns, diagnose, profile_test, quick_fit, score_test
from legged_tendon.sysid.effects import EffectError, EffectInstance, get_effect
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
    """Result of :func:`run_loop`."""

    initial: CompareResult
    final: CompareResult
    model: Model
    ladder: list[LadderStep]
    iterations: list[Iteration]
    stop_reason: str

    @property
    def accepted(self) -> list[LadderStep]:
        return [s for s in self.ladder if s.accepted]


def run_loop(model: Model, *, max_effects: int = 3, tries: int = 3, alpha: float = 0.01,
             effects: Sequence[str] | None = None, progress: Callable[[str], None] | None = None) -> LoopResult:
    """Compare, diagnose, add, refit and accept on held-out data until nothing is missing."""
    say = progress or (lambda s: None)
    nominal = model.with_instances(())
    initial = compare_prediction(prediction_of(model))
    current = evaluate_step(model, "nominal" if not model.instances else "start")
    ladder = [current]
    iterations: list[Iteration] = []
    reason = f"reached the maximum of {max_effects} added effects"
    for it in range(max_effects):
        say(f"diagnosing (round {it + 1}): {len(model.instances)} effect(s) in the model")
        diag = diagnose(model, effects=effects, alpha=alpha, progress=say)
        iteration = Iteration(diag)
        iterations.append(iteration)
        sig = diag.significant
        if not sig:
            reason = "no significant candidate effect left"
            break
        for cand in sig[:tries]:
            say(f"refitting with {cand.label} (+{len(cand.effect.params)} parameters)")
            fit = refit(nominal, list(model.instances) + [cand.instance()])
            new = model.with_instances(fit.instances)
            step = evaluate_step(new, f"+ {cand.label}", fit)
            step.d_aic, step.d_bic = step.aic - current.aic, step.bic - current.bic
            step.accepted = accepts(step, current)
            ladder.append(step)
            iteration.tried.append(step)
            verdict = "accepted" if step.accepted else "rejected"
            say(f"  {cand.label}: held-out RSS {current.rss_held:.4g} -> {step.rss_held:.4g} ({verdict})")
            if step.accepted:
                model, current = new, step
                iteration.accepted = step
                break
        if iteration.accepted is None:
            reason = "no candidate improved the held-out error"
            break
    final = compare_prediction(prediction_of(model))
    return LoopResult(initial, final, model, ladder, iterations, reason)
