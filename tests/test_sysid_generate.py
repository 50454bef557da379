"""Hidden-effect data generator: log contents and metadata, the sensor pipeline, parameter draws,
jumping-rollout input (any Log with q, qd, tau_cmd), determinism and bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.kernels.transmission_ref import joint_to_motor_pos
from legged_tendon.measurements import BIPED_JOINT_NAMES, Log, LogError, read_log, validate_log, write_log
from legged_tendon.actuator.effects import EffectError, get_effect
from legged_tendon.sysid.excitation import ExcitationConfig, default_pose, joint_ranges
from legged_tendon.sysid.generate import GeneratorConfig, HiddenEffect, generate
from legged_tendon.sysid.sensors import SensorConfig

SHORT = ExcitationConfig(duration=3.0)


@pytest.fixture(scope="module")
def robot():
    return load_robot_params()


def test_log_contents_and_metadata(params, robot, tmp_path):
    log = generate(params, robot, [HiddenEffect("backlash", "right_hip_yaw", {"b": 0.03})], GeneratorConfig(SHORT))
    validate_log(log)
    for ch in ("q", "qd", "m_pos", "m_vel", "tau_cmd", "tau_m", "tau_j", "tau_m_bound", "tau_j_safe"):
        assert log[ch].shape == (1500, 10)
    h = log.meta["hidden_effect"]
    assert (h["name"], h["joint"], h["params"]) == ("backlash", "right_hip_yaw", {"b": 0.03})
    assert h["effects"][0]["units"] == {"b": "rad"} and h["visibility"] > 0
    assert log.meta["source"] == "generator"
    assert log.meta["conventions"]["tendon_stretch"] == "stretch"
    assert log.meta["sensor_pipeline"]["delay_s"] == pytest.approx(0.002)
    back = read_log(write_log(log, tmp_path / "g.npz"))
    np.testing.assert_array_equal(back["tau_j"], log["tau_j"])
    assert back.meta["hidden_effect"]["params"] == {"b": 0.03}


def test_scripted_motion_stays_in_the_joint_ranges(params, robot):
    log = generate(params, robot, [], GeneratorConfig(SHORT))
    lo, hi = joint_ranges(robot).T
    assert np.all(log["q"] > lo) and np.all(log["q"] < hi)
    assert np.all(np.abs(log["q"] - default_pose(robot)) <= SHORT.motion_amplitude + 1e-3)
    peak = np.tile(params.peak_torque, 2)
    assert np.all(np.abs(log["tau_cmd"]) <= 0.95 * peak + 1e-9)


def test_ideal_sensors_reproduce_the_true_states_with_the_delay(params, robot):
    ideal = SensorConfig(joint_bits=32, motor_bits=32, encoder_noise_lsb=0.0, tau_m_noise=0.0, tau_m_bits=32,
                         tau_j_noise=0.0, delay_s=0.004)
    t = np.arange(1000) / 500.0
    q = 0.2 * np.sin(2 * np.pi * 1.3 * t[:, None] + np.arange(10)) + default_pose(robot)
    qd = 0.2 * 2 * np.pi * 1.3 * np.cos(2 * np.pi * 1.3 * t[:, None] + np.arange(10))
    src = Log({"time": t, "q": q, "qd": qd, "tau_cmd": np.zeros((1000, 10))},
              {"robot": "tendon_biped", "rate_hz": 500.0, "joint_names": list(BIPED_JOINT_NAMES)})
    log = generate(params, robot, [], GeneratorConfig(sensors=ideal, elastic="none"), source_log=src)
    np.testing.assert_allclose(log["q"][2:], q[:-2], atol=1e-8)  # 4 ms = 2 samples late
    np.testing.assert_allclose(log["m_pos"][2:], joint_to_motor_pos(q, params.torque_map(), 2)[:-2], atol=1e-8)
    np.testing.assert_allclose(log["tau_m"], 0.0, atol=1e-12)


def test_quantisation_and_noise_levels(params, robot):
    sc = SensorConfig()
    log = generate(params, robot, [], GeneratorConfig(SHORT, sensors=sc))
    lq = 2 * math.pi / 2**sc.joint_bits
    lm = 2 * math.pi / 2**sc.motor_bits
    np.testing.assert_allclose(log["q"] / lq, np.round(log["q"] / lq), atol=1e-6)
    np.testing.assert_allclose(log["m_pos"] / lm, np.round(log["m_pos"] / lm), atol=1e-6)
    step = 2.5 * np.tile(params.peak_torque, 2) / 2**sc.tau_m_bits
    np.testing.assert_allclose(log["tau_m"] / step, np.round(log["tau_m"] / step), atol=1e-6)


def test_given_and_random_parameters(params, robot):
    log = generate(params, robot, [HiddenEffect("stribeck", "left_knee_pitch", {"F_c": 1.0})], GeneratorConfig(SHORT))
    p = log.meta["hidden_effect"]["params"]
    assert p["F_c"] == 1.0
    eff = get_effect("stribeck")
    for par in eff.params:
        if par.name != "F_c":
            assert any(lo <= p[par.name] <= hi for lo, hi in par.gen), (par.name, p[par.name])
    assert log.meta["hidden_effect"]["visibility"] >= GeneratorConfig().min_visibility


def test_two_hidden_effects(params, robot):
    hidden = [HiddenEffect("delay", "left_hip_pitch"), HiddenEffect("tendon_slack", "right_ankle_pitch")]
    log = generate(params, robot, hidden, GeneratorConfig(SHORT))
    assert [e["name"] for e in log.meta["hidden_effect"]["effects"]] == ["delay", "tendon_slack"]


def test_deterministic(params, robot):
    a = generate(params, robot, [HiddenEffect("dead_zone", 1)], GeneratorConfig(SHORT, seed=9))
    b = generate(params, robot, [HiddenEffect("dead_zone", 1)], GeneratorConfig(SHORT, seed=9))
    c = generate(params, robot, [HiddenEffect("dead_zone", 1)], GeneratorConfig(SHORT, seed=10))
    for ch in a.channels:
        np.testing.assert_array_equal(a[ch], b[ch])
    assert not np.array_equal(a["tau_m"], c["tau_m"])


def test_rollout_input_keeps_its_other_channels(params, robot):
    T = 600
    t = np.arange(T) / 50.0
    q = default_pose(robot) + 0.1 * np.sin(t)[:, None]
    src = Log({"time": t + 3.0, "q": q, "qd": 0.1 * np.cos(t)[:, None] * np.ones((1, 10)),
               "tau_cmd": 5 * np.sin(3 * t)[:, None] * np.ones((1, 10)), "contact": np.ones((T, 2)),
               "base_pos": np.tile([0.0, 0.0, 0.9], (T, 1)), "x_foot_z": np.zeros((T, 2))},
              {"robot": "tendon_biped", "rate_hz": 50.0, "joint_names": list(BIPED_JOINT_NAMES), "source": "play",
               "task": "biped_jump"})
    log = generate(params, robot, [HiddenEffect("coulomb_viscous", "left_knee_pitch")], GeneratorConfig(), source_log=src)
    assert log.meta["task"] == "biped_jump" and log.meta["source"] == "generator"
    np.testing.assert_array_equal(log["contact"], src["contact"])
    np.testing.assert_array_equal(log["base_pos"], src["base_pos"])
    np.testing.assert_array_equal(log["tau_cmd"], src["tau_cmd"])
    assert log.time[0] == 0.0 and log.rate_hz == 50.0


@pytest.mark.parametrize("hidden, msg", [
    ([HiddenEffect("no_such", "left_knee_pitch")], "unknown effect 'no_such'"),
    ([HiddenEffect("tendon_slack", "left_hip_roll")], "does not apply to joint 'left_hip_roll'"),
    ([HiddenEffect("delay", "left_elbow")], "unknown joint 'left_elbow'"),
    ([HiddenEffect("delay", 12)], "joint index 12 outside"),
    ([HiddenEffect("delay", "left_hip_roll", {"d": 1.0})], "outside its physical bounds"),
    ([HiddenEffect("delay", "left_hip_roll", {"tau": 0.01})], "unknown parameter"),
])
def test_bad_hidden_effects(params, robot, hidden, msg):
    with pytest.raises(EffectError, match=msg):
        generate(params, robot, hidden, GeneratorConfig(SHORT))


def test_bad_source_log_and_config(params, robot):
    src = Log({"time": np.arange(100) / 50.0, "q": np.zeros((100, 10))},
              {"robot": "tendon_biped", "rate_hz": 50.0, "joint_names": list(BIPED_JOINT_NAMES)})
    with pytest.raises(LogError, match="missing required channel 'qd'"):
        generate(params, robot, [], GeneratorConfig(), source_log=src)
    with pytest.raises(ValueError, match="elastic"):
        GeneratorConfig(elastic="taut")
    with pytest.raises(ValueError, match="fewer than 200 samples"):
        ExcitationConfig(duration=0.1)
    with pytest.raises(ValueError, match="sensor.joint_bits"):
        SensorConfig(joint_bits=2)
    with pytest.raises(ValueError, match="tau_j_noise"):
        SensorConfig(tau_j_noise=-1.0)
