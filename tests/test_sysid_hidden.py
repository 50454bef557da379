"""Done criteria of the workbench on generated data with a hidden effect, for every built-in effect:
the diagnosis ranks the true (effect, joint) first, the refit's 95 % interval contains every true
parameter, and the held-out error of the affected columns falls to near the sensor noise floor.
Data without a hidden effect: nothing is flagged.

Logs: 8 s at 500 Hz of the scripted excitation, default sensor pipeline, fixed seed. The noise floor
is written out here from the sensor settings (noise and quantisation), not taken from the workbench.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.sysid.diagnose import affected_columns, diagnose
from legged_tendon.actuator.effects import BUILTIN, get_effect
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.model import usable_columns
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.sensors import SensorConfig
from legged_tendon.sysid.workflow import fit_effect

SEED = 0
DURATION = 8.0
NEAR_FLOOR = 1.10  # held-out RMS / noise floor of every column the effect changes

# effect -> joint it is hidden at (direct-drive hips and tendon joints, both legs)
CASES = {
    "delay": "right_hip_pitch", "motor_lag": "left_ankle_pitch", "dead_zone": "left_hip_roll",
    "current_saturation": "left_knee_pitch", "torque_speed_saturation": "left_knee_pitch",
    "coupling_error": "right_ankle_pitch", "asymmetric_efficiency": "left_hip_yaw",
    "capstan_friction": "right_knee_pitch", "coulomb_viscous": "left_hip_pitch", "stribeck": "right_hip_roll",
    "sensor_offset_scale": "left_ankle_pitch", "tendon_stiffness": "right_ankle_pitch",
    "tendon_slack": "left_knee_pitch", "backlash": "right_hip_yaw",
    "cogging": "right_knee_pitch", "thermal_derating": "left_hip_pitch", "joint_spring": "right_hip_roll",
    "joint_encoder_scale": "left_hip_yaw", "encoder_offset": "right_hip_pitch",
}


def floor(sensors: SensorConfig, params) -> dict[str, np.ndarray]:
    """Sensor-noise RMS per column: Gaussian noise plus uniform quantisation error (step^2 / 12)."""
    lq = 2 * math.pi / 2**sensors.joint_bits
    lm = 2 * math.pi / 2**sensors.motor_bits
    peak = np.tile(params.peak_torque, 2)
    adc = 2.5 * peak / 2**sensors.tau_m_bits
    A = params.torque_map()
    vq = (sensors.encoder_noise_lsb * lq) ** 2 + lq**2 / 12
    vm = (sensors.encoder_noise_lsb * lm) ** 2 + lm**2 / 12
    return {"tau_m": np.sqrt(sensors.tau_m_noise**2 + adc**2 / 12),
            "tau_j": np.full(10, sensors.tau_j_noise),
            "enc_err": np.sqrt(vm + vq * np.tile((A**2).sum(axis=0), 2))}


@pytest.fixture(scope="module")
def robot():
    return load_robot_params()


def _log(params, robot, hidden):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=DURATION), seed=SEED)
    return generate(params, robot, hidden, cfg), cfg


def test_every_builtin_effect_has_a_case():
    assert set(CASES) == {cls.name for cls in BUILTIN}


@pytest.mark.parametrize("name", list(CASES))
def test_hidden_effect_is_found_fitted_and_explained(params, robot, name):
    joint = CASES[name]
    log, cfg = _log(params, robot, [HiddenEffect(name, joint)])
    truth = log.meta["hidden_effect"]["params"]
    assert log.meta["hidden_effect"]["joint"] == joint
    model = ActuatorBackend(params).model(log)
    diag = diagnose(model, evidence_top=1)
    assert diag.top is not None, f"nothing significant for hidden {name}@{joint}"
    assert diag.top.label == f"{name}@{joint}", [c.label for c in diag.candidates[:3]]
    assert diag.top.evidence is not None and diag.top.evidence.text
    fit = fit_effect(model, name, joint)
    for est in fit.estimates:
        assert est.contains(truth[est.param]), f"{est.name}: true {truth[est.param]:.6g} outside {est.ci}"
    fitted = model.with_instances(fit.instances)
    res = fitted.residual()
    nom = model.residual()
    fl = floor(cfg.sensors, params)
    j = log.joint_names.index(joint)
    cols = affected_columns(model, get_effect(name), j, usable_columns(model.data))
    held = model.data.held
    for ch, k in cols:
        rms = math.sqrt(float(np.mean(res[ch][held, k] ** 2)))
        before = math.sqrt(float(np.mean(nom[ch][held, k] ** 2)))
        assert rms <= NEAR_FLOOR * fl[ch][k], f"{ch}[{log.joint_names[k]}]: held-out RMS {rms:.4g} vs floor {fl[ch][k]:.4g}"
        assert rms <= before
    worst = max(math.sqrt(float(np.mean(nom[ch][held, k] ** 2))) / fl[ch][k] for ch, k in cols)
    assert worst > 2.0, "the hidden effect was not visible above the noise"


def test_no_hidden_effect_flags_nothing(params, robot):
    log, cfg = _log(params, robot, [])
    assert log.meta["hidden_effect"]["effects"] == []
    model = ActuatorBackend(params).model(log)
    diag = diagnose(model)
    assert diag.significant == [], [c.label for c in diag.significant]
    assert diag.flagged_alarms == []
    assert len(diag.candidates) > 100
    res = model.residual()
    fl = floor(cfg.sensors, params)
    for ch in res:
        rms = np.sqrt(np.mean(res[ch][model.data.held] ** 2, axis=0))
        np.testing.assert_array_less(rms, NEAR_FLOOR * fl[ch])
