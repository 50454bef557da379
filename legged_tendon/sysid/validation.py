"""Validation of the workbench on generated data: does it find, and correctly bound, a hidden effect?

``coverage_study`` generates logs with one hidden effect (random parameters, one seed each), fits that
effect and counts how often the 95 % interval contains the true value and how close the held-out
residual gets to the sensor noise floor. The noise floor (:func:`.sensors.noise_floor`) is the RMS of
the sensor noise alone per output column, computed from the sensor configuration (not from a fit).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.assets.robot_params import RobotParams
from legged_tendon.sysid.data import ReplayConfig
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.refit import FitResult
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.sensors import noise_floor
from legged_tendon.sysid.workflow import fit_effect
from legged_tendon.utils.eta import Eta


@dataclass
class CoverageRow:
    """One seed of a coverage study."""

    seed: int
    true: dict[str, float]
    fit: FitResult
    held_ratio: float  # held-out RMS / noise floor, worst affected column
    covered: dict[str, bool] = field(default_factory=dict)


def coverage_study(params: ActuatorParams, robot: RobotParams, effect: str, joint: str, seeds: list[int],
                   config: GeneratorConfig | None = None, replay: ReplayConfig | None = None,
                   progress: Callable[[str], None] | None = None) -> list[CoverageRow]:
    """Fit ``effect`` hidden at ``joint`` for each seed; see the module doc. ``progress`` gets one line per
    seed with the time left."""
    config = config or GeneratorConfig()
    replay = replay or ReplayConfig()
    rows = []
    floor = noise_floor(config.sensors, params)
    eta = Eta(max(len(seeds), 1))
    for s in seeds:
        cfg = GeneratorConfig(config.excitation, config.sensors, config.elastic, config.clip_mode, s)
        log = generate(params, robot, [HiddenEffect(effect, joint)], cfg)
        true = log.meta["hidden_effect"]["params"]
        model = ActuatorBackend(params, config=replay).model(log)
        fit = fit_effect(model, effect, joint)
        fitted = model.with_instances(fit.instances)
        res = fitted.residual()
        held = model.data.held
        ratio = 0.0
        for c, j in fit.columns:
            ratio = max(ratio, math.sqrt(float(np.mean(res[c][held, j] ** 2))) / floor[c][j])
        cov = {e.param: e.contains(true[e.param]) for e in fit.estimates}
        rows.append(CoverageRow(s, true, fit, ratio, cov))
        if progress is not None:
            progress(f"coverage {effect}@{joint}: seed {s} fitted ({eta.step()})")
    return rows


def format_coverage(effect: str, rows: list[CoverageRow]) -> str:
    """Table: per parameter the share of seeds whose interval covers the truth, mean |z|, worst ratio."""
    names = list(rows[0].covered) if rows else []
    lines = [f"coverage of {effect}: {len(rows)} seeds"]
    for n in names:
        ests = [r.fit.estimates[[e.param for e in r.fit.estimates].index(n)] for r in rows]
        if all(e.ci_method.startswith("held") for e in ests):  # an integer design parameter: no interval
            hit = np.mean([e.value == r.true[n] for e, r in zip(ests, rows)])
            lines.append(f"  {n:10s} held at the screening's integer (no interval): equal to the truth in "
                         f"{100 * hit:5.1f} % of seeds")
            continue
        cov = np.mean([r.covered[n] for r in rows])
        z = [abs(e.value - r.true[n]) / max(e.stderr, 1e-300) for e, r in zip(ests, rows)]
        lines.append(f"  {n:10s} 95% CI covers the truth in {100 * cov:5.1f} % of seeds; median |z| {np.median(z):.2f}")
    lines.append(f"  held-out RMS / noise floor (worst fitted column): median {np.median([r.held_ratio for r in rows]):.3f}, "
                 f"max {max(r.held_ratio for r in rows):.3f}")
    return "\n".join(lines)
