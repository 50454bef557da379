"""The extension point: user effects registered with register_effect take part in the whole loop."""

from __future__ import annotations

import re

import numpy as np
import pytest

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.sysid.diagnose import diagnose
from legged_tendon.actuator.effects import (
    Effect,
    EffectError,
    Param,
    effect_names,
    get_effect,
    register_effect,
    unregister_effect,
)
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.workflow import fit_effect


class MotorCogging(Effect):
    """Cogging torque of a motor: u' = u + A_c sin(n theta_m), n = 6 (rigid motor angle A^T q)."""

    name = "test_motor_cogging"
    title = "motor cogging"
    stages = ("motor",)
    index = "motor"
    params = (Param("A_c", "N*m", 0.0, 5.0, 0.0, ((0.6, 1.2),), doc="cogging amplitude"),)
    channels = ("tau_m", "tau_j", "enc_err")

    def apply(self, stage, sig, theta, joint, inputs):
        leg, i = inputs.leg_of(joint)
        theta_m = inputs.q[:, leg * inputs.M: (leg + 1) * inputs.M] @ inputs.A[:, i]
        sig.u[:, :, joint] += theta[:, 0][:, None] * np.sin(6.0 * theta_m)[None, :]


@pytest.fixture
def cogging():
    register_effect(MotorCogging)
    yield get_effect("test_motor_cogging")
    unregister_effect("test_motor_cogging")


def test_registered_effect_is_found_and_fitted(params, cogging):
    assert "test_motor_cogging" in effect_names()
    robot = load_robot_params()
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=6.0), seed=4)
    log = generate(params, robot, [HiddenEffect("test_motor_cogging", "left_hip_roll", {"A_c": 0.9})], cfg)
    assert log.meta["hidden_effect"]["name"] == "test_motor_cogging"
    model = ActuatorBackend(params).model(log)
    diag = diagnose(model, effects=["test_motor_cogging", "coulomb_viscous", "dead_zone", "delay"], evidence_top=1)
    assert diag.top is not None and diag.top.label == "test_motor_cogging@left_hip_roll"
    fit = fit_effect(model, "test_motor_cogging", "left_hip_roll")
    est = fit.estimate("test_motor_cogging@left_hip_roll", "A_c")
    assert est.contains(0.9), est


def test_duplicate_and_unknown_names(cogging):
    with pytest.raises(EffectError, match="already registered"):
        register_effect(MotorCogging)
    register_effect(MotorCogging, replace=True)
    with pytest.raises(EffectError, match="unknown effect 'nope'"):
        get_effect("nope")
    with pytest.raises(EffectError, match="unknown effect"):
        unregister_effect("nope")


def _effect(**over):
    attrs = {"name": "bad_effect", "stages": ("motor",), "index": "motor",
             "params": (Param("a", "1", 0.0, 1.0, 0.0, ((0.1, 0.2),)),), "channels": ("tau_m",),
             "apply": lambda self, stage, sig, theta, joint, inputs: None}
    attrs.update(over)
    return type("BadEffect", (Effect,), attrs)


@pytest.mark.parametrize("over, msg", [
    ({"name": ""}, "'name' must be a non-empty identifier"),
    ({"stages": ("gearbox",)}, "'stages' must be a non-empty subset"),
    ({"index": "leg"}, "'index' must be one of"),
    ({"params": ()}, "'params' must be a non-empty tuple"),
    ({"channels": ("q",)}, "'channels' must name"),
    ({"screen": "guess"}, "'screen' must be one of"),
    ({"screen": "profile", "profile_param": "zz"}, "needs profile_param"),
    ({"apply": Effect.apply}, "must implement apply"),
])
def test_malformed_effect_definitions_are_rejected(over, msg):
    with pytest.raises(EffectError, match=msg):
        register_effect(_effect(**over))
    assert "bad_effect" not in effect_names()


def test_register_rejects_non_effects():
    with pytest.raises(EffectError, match="expected an Effect subclass"):
        register_effect(int)


@pytest.mark.parametrize("args, msg", [
    (("a", "1", 1.0, 0.0, 0.5, ((0.6, 0.7),)), "need lower <= null <= upper"),
    (("a", "1", 0.0, 1.0, 2.0, ((0.6, 0.7),)), "need lower <= null <= upper"),
    (("a", "1", 0.0, 1.0, 0.0, ((0.6, 1.7),)), "outside the bounds"),
    (("a", "1", 0.0, 1.0, 0.0, ()), "at least one interval"),
    (("a b", "1", 0.0, 1.0, 0.0, ((0.1, 0.2),)), "must be an identifier"),
    (("a", "1", 0.0, float("inf"), 0.0, ((0.1, 0.2),)), "finite numbers"),
])
def test_param_validation(args, msg):
    with pytest.raises(EffectError, match=msg):
        Param(*args)


def test_parameter_vectors_are_checked():
    eff = get_effect("coulomb_viscous")
    # missing names take their null
    assert eff.to_dict(eff.to_vector({"F_c": 2.0})) == {**eff.to_dict(eff.null()), "F_c": 2.0}
    assert eff.to_dict(eff.to_vector({"F_c": 2.0}))["b"] == 0.0
    with pytest.raises(EffectError, match="unknown parameter"):
        eff.to_vector({"Fc": 1.0})
    with pytest.raises(EffectError, match=re.escape("effect 'coulomb_viscous': F_c = -1.0 N*m outside its physical "
                                                     "bounds [0.0, 30.0]")):
        eff.to_vector({"F_c": -1.0})
    # the value's repr (no rounding that would hide why it is out), no unit for a dimensionless parameter
    with pytest.raises(EffectError, match=re.escape("effect 'current_saturation': rho = 0.19999999999999996 outside "
                                                     "its physical bounds [0.2, 1.0]")):
        get_effect("current_saturation").to_vector({"rho": 1.0 - 0.8})
    p = len(eff.params)
    with pytest.raises(EffectError, match=f"expected {p} parameters, got {p + 1}"):
        eff.to_vector(np.zeros(p + 1))
    with pytest.raises(EffectError, match="finite"):
        eff.to_vector(np.r_[np.nan, eff.null()[1:]])
