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
    assert f"tau_j of {KNEE} is -" in w and "x (A tau_m)" in w and w.endswith(
        "(left out of the fit; flip its sign in the logger, or with scale = -1 in a column map, to use it: "
        "docs/log_schema.md)")
    data = prepare(log.with_channels({"tau_j": tj}), params, ReplayConfig())
    assert data.left_out["tau_j"].tolist() == [k == j for k in range(log.num_joints)]
    assert not data.left_out["tau_m"].any() and not _warn(data, "holds one value")
    tm = log["tau_m"].copy()
    tm[:, j] *= -1.0
    data_m = prepare(log.with_channels({"tau_m": tm}), params, ReplayConfig())
    (wm,) = _warn(data_m, "x the commanded torque")
    assert f"tau_m of {KNEE} is -" in wm and "(left out of the fit;" in wm
    assert data_m.left_out["tau_m"].tolist() == [k == j for k in range(log.num_joints)]
    hip = log.joint_names.index("left_hip_pitch")  # couples into the knee: its flip is no joint-sensor slip
    tm = log["tau_m"].copy()
    tm[:, hip] *= -1.0
    data_h = prepare(log.with_channels({"tau_m": tm}), params, ReplayConfig())
    assert not data_h.left_out["tau_j"].any() and not _warn(data_h, "x (A tau_m)")
    assert data_h.left_out["tau_m"].tolist() == [k == hip for k in range(log.num_joints)]
    no_tm = log.with_channels({"tau_j": tj}).subset([c for c in log.channels if c != "tau_m"])
    (w2,) = _warn(prepare(no_tm, params, ReplayConfig()), "sign convention")  # judged against A tau_cmd then
    assert f"tau_j of {KNEE} is -" in w2 and "x (A tau_cmd)" in w2


def test_dead_channels_are_named_and_a_dead_torque_channel_is_left_out(log, params):
    j = log.joint_names.index(KNEE)
    mp = log["m_pos"].copy()
    mp[:, j] = 0.25
    (w,) = _warn(prepare(log.with_channels({"m_pos": mp}), params, ReplayConfig()), "holds one value")
    assert w.endswith(f"m_pos of {KNEE} holds one value (0.25 rad) for the whole log: a dead sensor or a channel "
                      "that was never filled? (its encoder error left out of the fit)")
    assert prepare(log.with_channels({"m_pos": mp}), params, ReplayConfig()).left_out["enc_err"].tolist() == [
        k == j for k in range(log.num_joints)]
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


def test_one_dead_torque_column_is_left_out_of_the_fit_and_of_the_all_row(log, params):
    """One joint's torque sensor reads 0 for the whole log: that column gets no noise scale (the fit and every
    test leave it out) and the compare table's "all" row is the fit % of the other columns alone."""
    from legged_tendon.sysid.compare import compare_prediction
    from legged_tendon.sysid.metrics import fit_percent
    from legged_tendon.sysid.model import usable_columns
    from legged_tendon.sysid.replay import ActuatorBackend, prediction_of
    j = log.joint_names.index(KNEE)
    tj = log["tau_j"].copy()
    tj[:, j] = 0.0
    backend = ActuatorBackend(params)
    data = prepare(log.with_channels({"tau_j": tj}), params, ReplayConfig())
    (w,) = _warn(data, "holds one value")
    assert w.endswith(f"tau_j of {KNEE} holds one value (0 N*m) for the whole log: a dead sensor or a channel "
                      "that was never filled? (left out of the fit)")
    model = backend.model(data)
    assert not np.isfinite(data.sigma["tau_j"][j]) and np.isfinite(np.delete(data.sigma["tau_j"], j)).all()
    assert ("tau_j", j) not in usable_columns(data) and ("tau_m", j) in usable_columns(data)
    pred = prediction_of(model)
    row = compare_prediction(pred).fit("tau_j", "all", "held")
    live = [k for k in range(log.num_joints) if k != j]
    h = data.held
    assert row == pytest.approx(fit_percent(pred.measured["tau_j"][h][:, live], pred.predicted["tau_j"][h][:, live]))
    assert row > 90.0  # the nominal model on its own generator's log: the dead column would pull it far down
    assert fit_percent(pred.measured["tau_j"][h], pred.predicted["tau_j"][h]) < row - 5.0


def test_a_coupled_motors_cogging_is_no_unit_slip(params):
    """Cogging at the knee motor moves the ankle's tau_j (A mixes knee and ankle motors into it) by about its own
    size: tau_j / (A tau_m) is then about 1/2, the ankle's gear ratio, but the scaled prediction explains little
    of tau_j, so no "motor-side torque" warning; a real motor-side tau_j (divided by the ratio) still gets it."""
    from independent_plant import make_plant_log
    plant, _ = make_plant_log([{"name": "cogging", "joint": KNEE, "amplitude": 0.8, "n": 6}], seconds=4.0, seed=0)
    assert not _warn(prepare(plant, params, ReplayConfig()), "motor-side torque")
    nominal, _ = make_plant_log([], seconds=4.0, seed=0)
    ankle = nominal.joint_names.index("left_ankle_pitch")
    tj = nominal["tau_j"].copy()
    tj[:, ankle] /= params.k[ankle]
    (w,) = _warn(prepare(nominal.with_channels({"tau_j": tj}), params, ReplayConfig()), "motor-side torque")
    assert w.startswith(f"{nominal.meta['source']}: tau_j of left_ankle_pitch is 0.4") and "gear ratio 2" in w
