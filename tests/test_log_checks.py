"""Plausibility warnings for the slips of a real robot's logger: a flipped torque sensor, dead channels."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements import LogError
from legged_tendon.sysid.data import ReplayConfig, prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate

KNEE = "left_knee_pitch"


@pytest.fixture(scope="module")
def log(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=3.0, rate_hz=500.0), seed=4)
    return generate(params, load_robot_params(ROBOT_TOML), [], cfg)


def _warn(data, text):
    return [w for w in data.warnings if text in w]


def test_a_clean_log_gets_no_sign_or_dead_channel_warning(log, params):
    data = prepare(log, params, ReplayConfig())
    assert not _warn(data, "sign convention") and not _warn(data, "holds one value")


def test_a_joint_torque_sensor_mounted_the_other_way_round_is_named(log, params):
    j = log.joint_names.index(KNEE)
    tj = log["tau_j"].copy()
    tj[:, j] *= -1.0
    (w,) = _warn(prepare(log.with_channels({"tau_j": tj}), params, ReplayConfig()), "sign convention")
    assert f"tau_j of {KNEE} is -" in w and "x (A tau_m)" in w
    no_tm = log.with_channels({"tau_j": tj}).subset([c for c in log.channels if c != "tau_m"])
    (w2,) = _warn(prepare(no_tm, params, ReplayConfig()), "sign convention")  # judged against A tau_cmd then
    assert f"tau_j of {KNEE} is -" in w2 and "x (A tau_cmd)" in w2


def test_dead_channels_are_named_and_a_dead_torque_channel_is_left_out(log, params):
    j = log.joint_names.index(KNEE)
    mp = log["m_pos"].copy()
    mp[:, j] = 0.25
    (w,) = _warn(prepare(log.with_channels({"m_pos": mp}), params, ReplayConfig()), "holds one value")
    assert w.endswith(f"m_pos of {KNEE} holds one value (0.25 rad) for the whole log: a dead sensor or a channel "
                      "that was never filled? (the fit compares it as measured)")
    data = prepare(log.with_channels({"tau_j": np.zeros_like(log["tau_j"])}), params, ReplayConfig())
    (w2,) = _warn(data, "holds one value")
    assert "tau_j of every joint holds one value (0 N*m)" in w2 and "(left out of the fit)" in w2
    assert "tau_j" not in data.measured and "tau_m" in data.measured
    both = log.with_channels({"tau_j": np.zeros_like(log["tau_j"]), "tau_m": np.ones_like(log["tau_m"])})
    with pytest.raises(LogError, match="or holds one value for the whole log"):
        prepare(both, params, ReplayConfig())
    still = log.with_channels({k: np.repeat(log[k][:1], log.num_samples, axis=0) for k in ("q", "m_pos", "tau_j")})
    assert not _warn(prepare(still, params, ReplayConfig()), "holds one value")  # nothing moves: no verdict


def test_torques_in_milli_newton_metres_are_named(log, params):
    milli = log.with_channels({k: 1000.0 * log[k] for k in ("tau_cmd", "tau_m", "tau_j")})
    data = prepare(milli, params, ReplayConfig())
    (w,) = _warn(data, "x the motor's peak torque")
    assert w.startswith(f"{log.meta['source']}: tau_cmd (tau_m too) of every joint reaches") and "logged in mN*m" in w
    cmd_only = prepare(log.with_channels({"tau_cmd": 1000.0 * log["tau_cmd"]}), params, ReplayConfig())
    (w2,) = _warn(cmd_only, "x the motor's peak torque")
    assert "tau_cmd of every joint" in w2
    assert not _warn(prepare(log, params, ReplayConfig()), "x the motor's peak torque")
