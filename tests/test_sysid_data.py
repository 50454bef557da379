"""Preparing logs for the replay: malformed logs are rejected with one-line messages; sensor-delay
alignment, splits, the offline state estimate and the encoder-error channel."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.kernels.transmission_ref import joint_to_motor_pos
from legged_tendon.measurements import BIPED_JOINT_NAMES, Log, LogError, write_log
from legged_tendon.sysid.data import ReplayConfig, input_noise, prepare
from legged_tendon.sysid.diagnose import diagnose
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.report import read_replay_log
from legged_tendon.sysid.sensors import SensorConfig


@pytest.fixture(scope="module")
def robot():
    return load_robot_params()


@pytest.fixture(scope="module")
def log(params, robot):
    return generate(params, robot, [], GeneratorConfig(excitation=ExcitationConfig(duration=4.0), seed=1))


def _without(log: Log, *names: str) -> Log:
    return Log({k: v for k, v in log.channels.items() if k not in names}, log.meta)


@pytest.mark.parametrize("mutate, msg", [
    (lambda lg: _without(lg, "tau_cmd"), "missing required channel 'tau_cmd'"),
    (lambda lg: _without(lg, "q", "m_pos"), "needs the joint angles 'q' or the motor angles 'm_pos'"),
    (lambda lg: _without(lg, "tau_m", "tau_j"), "needs a measured torque"),
    (lambda lg: lg.slice(0.0, 0.05), "too few"),
    (lambda lg: lg.slice(0.0, 0.3), "too short for a training and a held-out split"),
    (lambda lg: lg.with_channels({"q": np.where(np.arange(10)[None, :] == 7, np.nan, lg["q"])}),
     r"channel 'q' \(right_hip_yaw\) has no finite sample"),  # one dropped row is filled (test_dropouts.py)
    (lambda lg: lg.with_channels({"q": np.degrees(lg["q"]) * 40}), "degrees given instead of radians"),
    (lambda lg: lg.with_channels({}, {"sensor_pipeline": {"delay_s": "two"}}), "sensor_pipeline.delay_s"),
    (lambda lg: lg.with_channels({}, {"sensor_pipeline": {"delay_s": -0.1}}), "sensor_pipeline.delay_s"),
    (lambda lg: lg.with_channels({}, {"conventions": {"tendon_stretch": "elastic"}}), "tendon_stretch"),
])
def test_malformed_logs_are_rejected(params, log, mutate, msg):
    with pytest.raises(LogError, match=msg) as exc:
        prepare(mutate(log), params)
    assert "\n" not in str(exc.value)


def test_joint_count_must_fit_the_robot(params, log):
    names = [f"j{i}" for i in range(7)]
    chans = {k: (v[:, :7] if v.ndim == 2 else v) for k, v in log.channels.items()}
    bad = Log(chans, dict(log.meta, joint_names=names))
    with pytest.raises(LogError, match="7 joints do not fit robot 'tendon_biped' with 5 joints per leg"):
        prepare(bad, params)


def test_corrupt_and_unsupported_files(tmp_path):
    p = tmp_path / "log.npz"
    p.write_bytes(b"this is not a zip archive")
    with pytest.raises(LogError) as exc:
        read_replay_log(p)
    assert str(p) in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(LogError, match="cannot read .txt"):
        read_replay_log(tmp_path / "log.txt")
    with pytest.raises(LogError, match="file not found"):
        read_replay_log(tmp_path / "missing.npz")


def test_csv_without_a_required_channel_is_rejected(params, log, tmp_path):
    p = write_log(_without(log, "tau_cmd"), tmp_path / "log.csv")
    with pytest.raises(LogError, match="missing required channel 'tau_cmd'"):
        read_replay_log(p)
    p = write_log(_without(log, "q", "m_pos"), tmp_path / "no_angles.csv")
    with pytest.raises(LogError, match="needs the joint angles 'q' or the motor angles 'm_pos'"):
        read_replay_log(p)


@pytest.mark.parametrize("kw, msg", [({"velocity": "fast"}, "velocity"), ({"elastic": "soft"}, "elastic"),
                                     ({"sensor_delay": -1.0}, "sensor_delay"), ({"holdout_fraction": 0.9}, "holdout"),
                                     ({"block_s": 0.0}, "block_s"), ({"channels": ("q",)}, "channels")])
def test_bad_replay_config(kw, msg):
    with pytest.raises(ValueError, match=msg):
        ReplayConfig(**kw)


def test_splits(params, log):
    d = prepare(log, params)
    assert not np.any(d.train & d.held)
    np.testing.assert_array_equal(d.train | d.held, d.valid)
    assert not d.valid[0] and not d.valid[-d.delay_samples:].any()
    assert abs(d.held.sum() / d.valid.sum() - 1 / 3) < 0.05
    t = log.time
    assert np.all(d.held[d.valid] == ((np.floor(t / 0.25).astype(int) % 3) == 2)[d.valid])


def test_encoder_error_channel(params, log):
    d = prepare(log, params, ReplayConfig(sensor_delay=0.0))
    want = log["m_pos"] - joint_to_motor_pos(log["q"], params.torque_map(), 2)
    np.testing.assert_allclose(d.measured["enc_err"], want, atol=1e-12)


def test_sensor_delay_is_taken_from_the_log_and_realigned(params, robot):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=4.0), seed=2,
                          sensors=SensorConfig(delay_s=0.006))
    lg = generate(params, robot, [], cfg)
    assert lg.meta["sensor_pipeline"]["delay_s"] == pytest.approx(0.006)
    aligned = ActuatorBackend(params).model(lg)
    assert aligned.data.delay_samples == 3
    diag = diagnose(aligned, effects=["delay", "motor_lag"])
    assert diag.significant == []
    ignored = ActuatorBackend(params, config=ReplayConfig(sensor_delay=0.0)).model(lg)
    diag0 = diagnose(ignored, effects=["delay", "motor_lag"])
    assert diag0.top is not None and diag0.top.name == "delay"
    assert diag0.top.theta[0] == pytest.approx(0.006, rel=0.05)


def test_offline_state_estimate_removes_the_filter_lag(params, robot):
    t = np.arange(2000) / 500.0
    f = np.linspace(0.8, 2.0, 10)
    q = 0.3 * np.sin(2 * np.pi * f * t[:, None])
    qd = 0.3 * 2 * np.pi * f * np.cos(2 * np.pi * f * t[:, None])
    tau = 10.0 * np.sin(2 * np.pi * 3.0 * t[:, None] + np.arange(10))
    src = Log({"time": t, "q": q, "qd": qd, "tau_cmd": tau},
              {"robot": "tendon_biped", "rate_hz": 500.0, "joint_names": list(BIPED_JOINT_NAMES)})
    lg = generate(params, robot, [], GeneratorConfig(seed=3), source_log=src)
    off = prepare(lg, params).inputs.qd
    logged = prepare(lg, params, ReplayConfig(velocity="logged")).inputs.qd
    v = slice(10, -10)
    err_off = np.sqrt(np.mean((off[v] - qd[v]) ** 2))
    err_log = np.sqrt(np.mean((logged[v] - qd[v]) ** 2))
    assert err_off < 0.2 * err_log
    sq, _ = input_noise(prepare(lg, params))
    lsb = 2 * np.pi / 2**18
    np.testing.assert_allclose(sq, lsb * np.sqrt(1 + 1 / 12), rtol=0.15)
