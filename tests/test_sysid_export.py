"""Export of fitted parameters into a copy of actuators.toml ([[effects]], J_m2j), loader round trip,
domain-randomisation ranges, and the loader's checks of [[effects]]."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.assets.actuator_params import ActuatorParamsError, load_actuator_params
from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.actuator.effects import EffectError, EffectInstance, get_effect
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.actuator.spec import effects_from_params
from legged_tendon.sysid.export import ExportError, dr_ranges, export_params, write_dr_ranges
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.refit import ParamEstimate
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.workflow import fit_effect

NAMES = [f"{leg}_{j}" for leg in ("left", "right") for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch",
                                                              "ankle_pitch")]


@pytest.fixture(scope="module")
def fitted(params):
    robot = load_robot_params()
    log = generate(params, robot, [HiddenEffect("coulomb_viscous", "left_knee_pitch", {"F_c": 2.0, "b": 0.4})],
                   GeneratorConfig(excitation=ExcitationConfig(duration=5.0), seed=2))
    model = ActuatorBackend(params).model(log)
    return log, model, fit_effect(model, "coulomb_viscous", "left_knee_pitch")


def test_export_writes_a_loadable_copy_with_provenance(params, fitted, tmp_path):
    log, model, fit = fitted
    before = params.path.read_bytes()
    _, loaded = export_params(params, fit.instances, fit.estimates, NAMES, tmp_path / "fit.toml", rid="report-X")
    assert params.path.read_bytes() == before, "the source file was modified"
    assert len(loaded.effects) == 1
    e = loaded.effects[0]
    assert e["name"] == "coulomb_viscous" and e["joint"] == "left_knee_pitch"
    est = fit.estimate("coulomb_viscous@left_knee_pitch", "F_c")
    assert e["params"]["F_c"] == est.value
    assert e["units"]["F_c"] == "N*m"
    assert e["sources"]["F_c"].startswith("fitted: report-X, 95% CI [")
    assert f"{est.ci[0]:.6g}" in e["sources"]["F_c"]
    # nominal numbers unchanged
    np.testing.assert_array_equal(loaded.coupling_block, params.coupling_block)
    assert loaded.K == params.K
    # the exported file replays to the fitted model's prediction
    inst = effects_from_params(loaded, NAMES)
    again = ActuatorBackend(loaded, inst).model(log).outputs()
    want = model.with_instances(fit.instances).outputs()
    for ch in want:
        np.testing.assert_array_equal(again[ch], want[ch])


def test_export_refuses_to_overwrite(params, fitted, tmp_path):
    _, _, fit = fitted
    with pytest.raises(ExportError, match="refusing to overwrite the source file"):
        export_params(params, fit.instances, fit.estimates, NAMES, params.path)
    target = tmp_path / "a.toml"
    export_params(params, fit.instances, fit.estimates, NAMES, target)
    with pytest.raises(ExportError, match="exists"):
        export_params(params, fit.instances, fit.estimates, NAMES, target)
    export_params(params, fit.instances, fit.estimates, NAMES, target, overwrite=True)


def test_reexport_replaces_earlier_effects(params, fitted, tmp_path):
    _, _, fit = fitted
    _, loaded = export_params(params, fit.instances, fit.estimates, NAMES, tmp_path / "1.toml")
    second, loaded2 = export_params(loaded, fit.instances, fit.estimates, NAMES, tmp_path / "2.toml")
    assert len(loaded2.effects) == 1
    assert second.read_text().count("[[effects]]") == 1


def test_coupling_fitted_on_both_legs_goes_into_J(params, tmp_path):
    eff = get_effect("coupling_error")
    d_left, d_right = np.array([0.02, 0.04, -0.02]), np.array([0.04, 0.02, 0.0])
    insts = [EffectInstance(eff, 3, d_left), EffectInstance(eff, 8, d_right)]
    _, loaded = export_params(params, insts, [], NAMES, tmp_path / "j.toml")
    want = params.coupling_block.copy()
    want[1] += 0.5 * (d_left + d_right)
    np.testing.assert_allclose(loaded.coupling_block, want, atol=1e-6)
    assert loaded.effects == ()
    assert loaded.sources["coupling.J_m2j"].startswith("fitted:")
    # on one leg only it stays an effect
    _, one = export_params(params, insts[:1], [], NAMES, tmp_path / "k.toml")
    np.testing.assert_array_equal(one.coupling_block, params.coupling_block)
    assert [e["name"] for e in one.effects] == ["coupling_error"]


def _est(value, lo, hi, bounds=(0.0, 10.0)):
    return ParamEstimate("e@j", "p", "N*m", value, 0.1, (lo, hi), bounds, "jacobian (HAC)")


def test_dr_ranges(tmp_path):
    r = dr_ranges([_est(2.0, 1.8, 2.1), _est(0.1, 0.02, 0.2)])
    assert r[0]["low"] == pytest.approx(1.6) and r[0]["high"] == pytest.approx(2.2)
    assert r[1]["low"] == 0.0  # clipped to the physical bound
    assert r[1]["high"] == pytest.approx(0.3)
    path = write_dr_ranges(r, tmp_path / "dr.toml", "rid")
    assert "[ranges." in path.read_text()
    with pytest.raises(ValueError, match="widen"):
        dr_ranges([_est(1, 0, 2)], widen=0)


EFFECTS_OK = '''
[[effects]]
name = "coulomb_viscous"
joint = "left_knee_pitch"
F_c = { value = 1.5, unit = "N*m", source = "fitted: test" }
b = { value = 0.2, unit = "N*m*s/rad", source = "fitted: test" }
'''


def _file(tmp_path, params, extra: str):
    p = tmp_path / "actuators.toml"
    p.write_text(params.path.read_text() + extra)
    return p


def test_loader_accepts_effects_and_instances_are_built(params, tmp_path):
    loaded = load_actuator_params(_file(tmp_path, params, EFFECTS_OK))
    (inst,) = effects_from_params(loaded, NAMES)
    assert inst.name == "coulomb_viscous" and inst.joint == 3
    # the named parameters as written, the others (v_c) at their null
    assert inst.effect.to_dict(inst.theta) == {**inst.effect.to_dict(inst.effect.null()), "F_c": 1.5, "b": 0.2}


@pytest.mark.parametrize("extra, msg", [
    ("\n[[effects]]\njoint = \"left_knee_pitch\"\nF_c = { value = 1.0, unit = \"N*m\", source = \"x\" }\n", "'name' must be"),
    ("\n[[effects]]\nname = \"coulomb_viscous\"\nF_c = { value = 1.0, unit = \"N*m\", source = \"x\" }\n", "'joint' must be"),
    ("\n[[effects]]\nname = \"coulomb_viscous\"\njoint = \"left_knee_pitch\"\nF_c = 1.0\n", "must be a table"),
    ("\n[[effects]]\nname = \"coulomb_viscous\"\njoint = \"left_knee_pitch\"\nF_c = { value = \"a\", unit = \"N*m\", source = \"x\" }\n",
     "must be a finite number"),
    ("\n[[effects]]\nname = \"coulomb_viscous\"\njoint = \"left_knee_pitch\"\n", "no parameters"),
])
def test_loader_rejects_malformed_effects(params, tmp_path, extra, msg):
    with pytest.raises(ActuatorParamsError, match=msg):
        load_actuator_params(_file(tmp_path, params, extra))


def test_loader_rejects_effects_that_are_not_tables(params, tmp_path):
    p = tmp_path / "actuators.toml"
    p.write_text("effects = 3\n" + params.path.read_text())
    with pytest.raises(ActuatorParamsError, match="array of tables"):
        load_actuator_params(p)


@pytest.mark.parametrize("text, msg", [
    (EFFECTS_OK.replace("coulomb_viscous", "no_such_effect"), "unknown effect 'no_such_effect'"),
    (EFFECTS_OK.replace("left_knee_pitch", "left_elbow"), "unknown joint 'left_elbow'"),
    (EFFECTS_OK.replace("value = 1.5", "value = -1.5"), "outside its physical bounds"),
    (EFFECTS_OK.replace("b = {", "c = {"), "unknown parameter"),
])
def test_effects_are_checked_against_the_registry(params, tmp_path, text, msg):
    loaded = load_actuator_params(_file(tmp_path, params, text))
    with pytest.raises(EffectError, match=msg):
        effects_from_params(loaded, NAMES)
