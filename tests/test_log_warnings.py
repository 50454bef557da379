"""What a real log's numbers give away: sign and unit slips of the torques, an uncalibrated motor-encoder zero,
degrees for radians. Each is one warning line (grouped over joints), and a clean log gives none."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.sysid.data import prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate

HIPS = ("left_hip_pitch", "left_hip_roll", "left_hip_yaw", "right_hip_pitch", "right_hip_roll", "right_hip_yaw")


@pytest.fixture(scope="module")
def log(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=4.0, rate_hz=250.0), seed=5)
    return generate(params, load_robot_params(ROBOT_TOML), [], cfg)


def _warnings(log, params, **changes) -> list[str]:
    return list(prepare(log.with_channels(changes) if changes else log, params, source="run.csv").warnings)


def test_a_clean_log_gives_no_warning(log, params):
    assert _warnings(log, params) == []


def test_a_flipped_torque_sign_is_named(log, params):
    j = log.joint_names.index("right_knee_pitch")
    tm = log["tau_m"].copy()
    tm[:, j] *= -1.0
    (w,) = _warnings(log, params, tau_m=tm)
    assert w.startswith("run.csv: tau_m of right_knee_pitch is -") and "sign convention flipped" in w


def test_torque_in_another_unit_is_one_line_for_all_joints(log, params):
    (w,) = _warnings(log, params, tau_m=1000.0 * log["tau_m"])
    assert "tau_m of every joint is" in w and "another unit" in w


@pytest.mark.parametrize("kt", [0.1, 0.5])
def test_a_current_in_amps_is_named(log, params, kt):
    """tau_m logged as the motor current in A: tau_m / k_t, a factor of 1/k_t on every motor."""
    (w,) = _warnings(log, params, tau_m=log["tau_m"] / kt)
    assert "tau_m of every joint is" in w and "A of current" in w


def test_a_joint_side_motor_torque_names_the_gear_ratio(log, params):
    j = log.joint_names.index("right_knee_pitch")
    k = params.k[j % params.joints_per_leg]
    assert k != 1.0
    tm = log["tau_m"].copy()
    tm[:, j] *= k  # the torque at the joint, logged as the motor's
    (w,) = _warnings(log, params, tau_m=tm)
    assert w.startswith("run.csv: tau_m of right_knee_pitch is ") and f"gear ratio {k:g}): tau_m looks like a joint-side" in w


@pytest.mark.parametrize("factor", [0.8, 0.4])
def test_a_weaker_motor_is_no_unit_slip(log, params, factor):
    """A motor that gives less than its command (a strength error, an attenuation, a current saturation) is a
    model error, not a unit."""
    j = log.joint_names.index("left_knee_pitch")
    tm = log["tau_m"].copy()
    tm[:, j] *= factor
    assert _warnings(log, params, tau_m=tm) == []


def test_an_encoder_zero_offset_is_found_on_the_rigid_joints(log, params):
    (w,) = _warnings(log, params, m_pos=log["m_pos"] + 0.3)
    assert f"m_pos of 6 joints ({', '.join(HIPS)}) is offset from A^T q by 0.3 rad" in w
    assert "zero not calibrated" in w


def test_a_motor_angle_in_degrees_is_named(log, params):
    j = log.joint_names.index("left_hip_roll")
    m = log["m_pos"].copy()
    m[:, j] = np.degrees(m[:, j])
    ws = _warnings(log, params, m_pos=m)
    assert any("m_pos of left_hip_roll is" in w and "degrees" in w for w in ws), ws


def test_a_log_without_joint_torque_says_what_it_cannot_see(params):
    from legged_tendon.measurements import Log

    log = generate(params, load_robot_params(ROBOT_TOML), [],
                   GeneratorConfig(excitation=ExcitationConfig(duration=2.0, rate_hz=200.0), seed=2))
    assert not any("tau_j" in w for w in prepare(log, params).warnings)
    no_tj = Log({k: v for k, v in log.channels.items() if k != "tau_j"}, log.meta)
    (w,) = [w for w in prepare(no_tj, params).warnings if "no joint-torque channel" in w]
    assert "joint friction" in w and "--backend newton" in w
