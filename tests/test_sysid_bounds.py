"""Every parameter a search proposes is inside its physical bounds, even at a bound after the round trip
through the optimiser's scaling (a grid point at rho = 0.2 once came back as 0.19999999999999996 and
stopped the loop with an 'outside its physical bounds' error)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.actuator.effects import EffectInstance, effect_names, get_effect
from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate
from legged_tendon.sysid.model import Objective, usable_columns
from legged_tendon.sysid.problem import Problem
from legged_tendon.sysid.replay import ActuatorBackend


@pytest.fixture(scope="module")
def model(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=3.0, rate_hz=200.0), seed=1)
    return ActuatorBackend(params).model(generate(params, load_robot_params(ROBOT_TOML), [], cfg))


@pytest.mark.parametrize("name", effect_names())
def test_the_bounds_survive_the_scaling(model, name):
    eff = get_effect(name)
    data = model.data
    col = next(c for c in range(data.inputs.D) if eff.applicable(data.inputs, c))
    prob = Problem(model, [EffectInstance(eff, col, eff.null())], Objective(data, data.train, usable_columns(data)))
    lo, hi = eff.lower(), eff.upper()
    for theta in (lo, hi, lo + (hi - lo) * (1 - 1e-16), np.array([np.nextafter(v, -np.inf) for v in lo])):
        back = prob.to_theta(prob.to_x(theta))
        assert np.all(back >= lo) and np.all(back <= hi), (name, theta, back)
        EffectInstance(eff, col, back)  # a valid parameter: no EffectError
    assert np.allclose(prob.to_theta(prob.to_x(eff.null())), eff.null())
