"""An integer design parameter (the cogging period n): the screening picks it from a grid of every integer,
the fit holds it (no interval), and the coverage study counts how often it equals the truth."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.actuator.effects import EffectInstance, get_effect
from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.refit import refit
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.validation import coverage_study, format_coverage
from legged_tendon.sysid.workflow import fit_effect

JOINT = "right_knee_pitch"
TRUE = {"a_s": 1.0, "a_c": -0.6, "n": 7.0}


@pytest.fixture(scope="module")
def model(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=8.0), seed=3)
    log = generate(params, load_robot_params(), [HiddenEffect("cogging", JOINT, dict(TRUE))], cfg)
    return ActuatorBackend(params).model(log)


def test_parameter_vectors_hold_an_integer():
    eff = get_effect("cogging")
    assert eff.to_vector({"a_s": 0.5, "a_c": 0.0, "n": 6.4})[2] == 6.0
    assert eff.discrete().tolist() == [False, False, True]
    draws = np.array([eff.random_params(np.random.default_rng(s), None, 0) for s in range(20)])[:, 2]
    assert np.all(draws == np.round(draws)) and set(draws) <= {4.0, 5.0, 6.0, 7.0, 8.0}


def test_screening_picks_the_true_period_and_the_fit_holds_it(model):
    fit = fit_effect(model, "cogging", JOINT)  # the start comes from the screening's grid over n = 1..24
    est = {e.param: e for e in fit.estimates}
    assert est["n"].value == TRUE["n"] and est["n"].ci == (TRUE["n"], TRUE["n"]) and est["n"].stderr == 0.0
    assert est["n"].ci_method.startswith("held")
    for name in ("a_s", "a_c"):
        assert est[name].contains(TRUE[name]), (name, est[name].value, est[name].ci)


def test_the_fit_never_moves_the_period_from_its_start(model):
    eff = get_effect("cogging")
    j = model.data.joint_names.index(JOINT)
    start = EffectInstance(eff, j, eff.to_vector({"a_s": 0.5, "a_c": 0.0, "n": 5.0}))  # a wrong period
    fit = refit(model.with_instances(()), [start], eiv=0)
    n = [e for e in fit.estimates if e.param == "n"][0]
    assert n.value == 5.0 and n.ci == (5.0, 5.0)  # held: only a_s, a_c were fitted


def test_coverage_reports_the_integer_as_equal_to_the_truth(params):
    rows = coverage_study(params, load_robot_params(), "cogging", "left_knee_pitch", [100, 101])
    text = format_coverage("cogging", rows)
    hits = np.mean([[e for e in r.fit.estimates if e.param == "n"][0].value == r.true["n"] for r in rows])
    assert f"n          held at the screening's integer (no interval): equal to the truth in {100 * hits:5.1f} %" in text
    assert "a_s        95% CI covers the truth" in text and "1e+" not in text
