"""The log schema table, metadata helpers and the Log container (copy semantics, slicing, subsets).

Expected values are written out here (the schema's channel table), not taken from the code.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from legged_tendon.measurements import (
    BIPED_JOINT_NAMES,
    CHANNELS,
    SCHEMA_VERSION,
    ChannelSpec,
    Log,
    LogError,
    complete_meta,
    make_meta,
)

# (width, unit) per channel, written out here (the schema's specification), not read from the code.
EXPECTED_TABLE = {
    "time": (None, "s"),
    "q": ("D", "rad"), "qd": ("D", "rad/s"), "m_pos": ("D", "rad"), "m_vel": ("D", "rad/s"),
    "m_target": ("D", "rad"), "q_target": ("D", "rad"), "tau_cmd": ("D", "N*m"), "tau_m": ("D", "N*m"),
    "tau_j": ("D", "N*m"), "tau_j_safe": ("D", "N*m"), "tau_m_bound": ("D", "N*m"),
    "actions": ("D", "1"),
    "tau_j_safe_lo": ("D", "N*m"), "tau_m_bound_lo": ("D", "N*m"),  # lower ends of the bound intervals
    "base_pos": (3, "m"), "base_quat": (4, "1"), "base_lin_vel": (3, "m/s"), "base_ang_vel": (3, "rad/s"),
    "foot_force": (2, "N"), "contact": (2, "0/1"),
}


def _meta(**kw):
    return make_meta("tendon_biped", 50.0, **kw)


def _log(T: int = 20, rate: float = 50.0) -> Log:
    rng = np.random.default_rng(3)
    return Log({"time": np.arange(T) / rate, "q": rng.normal(size=(T, 10)), "x_extra": rng.normal(size=(T, 2))},
               make_meta("tendon_biped", rate))


def test_channel_table_matches_the_issue():
    assert set(CHANNELS) == set(EXPECTED_TABLE)
    for name, (width, unit) in EXPECTED_TABLE.items():
        spec = CHANNELS[name]
        assert isinstance(spec, ChannelSpec)
        assert (spec.width, spec.unit) == (width, unit), name
        assert spec.description, name
    assert [n for n, s in CHANNELS.items() if s.required] == ["time"]


def test_fixed_width_components_match_widths():
    assert CHANNELS["base_quat"].components == ("x", "y", "z", "w")
    assert CHANNELS["foot_force"].components == ("left", "right")
    for name, spec in CHANNELS.items():
        if isinstance(spec.width, int):
            assert len(spec.components) == spec.width, name


def test_biped_joint_order_left_then_right():
    assert BIPED_JOINT_NAMES == (
        "left_hip_pitch", "left_hip_roll", "left_hip_yaw", "left_knee_pitch", "left_ankle_pitch",
        "right_hip_pitch", "right_hip_roll", "right_hip_yaw", "right_knee_pitch", "right_ankle_pitch")


def test_make_meta_fields_and_conventions():
    meta = make_meta("tendon_biped", 200, source="hardware", task="jump", conventions={"extra": "x"})
    assert meta["schema_version"] == 1 == SCHEMA_VERSION
    assert meta["rate_hz"] == 200.0 and isinstance(meta["rate_hz"], float)
    assert meta["joint_names"] == list(BIPED_JOINT_NAMES)
    assert meta["source"] == "hardware" and meta["task"] == "jump"
    assert meta["conventions"]["quaternion"] == "xyzw"
    assert meta["conventions"]["motor_side"] == "theta_m = A^T q"
    assert meta["conventions"]["extra"] == "x"
    json.dumps(meta)  # serialisable as is


def test_complete_meta_fills_units_and_keeps_given_entries():
    meta = {"robot": "r", "rate_hz": np.float32(50.0), "joint_names": ["a"], "env_index": np.int64(3),
            "conventions": {"frames": "custom"}, "units": {"x_temp": "K"}}
    out = complete_meta(meta, ["time", "q", "base_quat", "x_temp", "x_other"])
    assert out["units"] == {"time": "s", "q": "rad", "base_quat": "1", "x_temp": "K", "x_other": ""}
    assert out["conventions"]["frames"] == "custom" and out["conventions"]["quaternion"] == "xyzw"
    assert out["schema_version"] == 1 and out["env_index"] == 3 and type(out["env_index"]) is int
    assert meta["units"] == {"x_temp": "K"}  # input untouched


def test_complete_meta_rejects_unserialisable():
    with pytest.raises(LogError, match="not JSON-serialisable"):
        complete_meta({"robot": "r", "obj": object()}, ["time"])


def test_log_error_is_one_line_value_error():
    err = LogError("a\nb  c\n")
    assert isinstance(err, ValueError) and str(err) == "a b c"


def test_log_copies_inputs_and_coerces_float64():
    q = np.ones((5, 10), dtype=np.float32)
    t = [0.0, 0.02, 0.04, 0.06, 0.08]
    log = Log({"time": t, "q": q}, {"robot": "r", "nested": {"k": [1]}})
    q[0, 0] = 7.0
    assert log.channels["q"][0, 0] == 1.0 and log.channels["q"].dtype == np.float64
    assert log.channels["time"].dtype == np.float64 and log.channels["time"].shape == (5,)
    meta = log.meta
    other = Log(log.channels, meta)
    other.channels["q"][1, 1] = 5.0
    other.meta["nested"]["k"].append(2)
    assert log.channels["q"][1, 1] == 1.0 and log.meta["nested"]["k"] == [1]


def test_log_structure_errors():
    with pytest.raises(LogError, match="'time': expected a 1-D"):
        Log({"time": np.zeros((3, 1))})
    with pytest.raises(LogError, match="'q': not numeric"):
        Log({"time": [0, 1], "q": [["a", "b"]]})
    with pytest.raises(LogError, match="'q': expected a 2-D"):
        Log({"time": [0, 1], "q": np.zeros((2, 3, 4))})
    with pytest.raises(LogError, match="meta must be a dict"):
        Log({"time": [0, 1]}, meta=[1])
    one_d = Log({"time": [0.0, 1.0], "x_a": [3.0, 4.0]})
    assert one_d.channels["x_a"].shape == (2, 1)


def test_log_helpers():
    log = _log(T=20, rate=50.0)
    assert log.num_samples == 20 and log.rate_hz == 50.0
    assert log.joint_names == list(BIPED_JOINT_NAMES) and log.num_joints == 10
    assert log.duration == pytest.approx(19 / 50.0)
    np.testing.assert_array_equal(log.joint("q", "left_knee_pitch"), log.channels["q"][:, 3])
    assert "q" in log and "qd" not in log
    with pytest.raises(LogError, match="no channel 'qd'"):
        log["qd"]
    with pytest.raises(LogError, match="unknown joint"):
        log.joint("q", "elbow")
    with pytest.raises(LogError, match="no 'rate_hz'"):
        _ = Log({"time": [0.0]}).rate_hz


def test_slice_is_half_open_and_copies():
    log = _log(T=20, rate=50.0)  # t = 0, 0.02, ..., 0.38
    part = log.slice(0.1, 0.2)  # samples 5..9 (0.10 <= t < 0.20)
    np.testing.assert_array_equal(part.time, np.arange(5, 10) / 50.0)
    np.testing.assert_array_equal(part.channels["q"], log.channels["q"][5:10])
    np.testing.assert_array_equal(part.channels["x_extra"], log.channels["x_extra"][5:10])
    assert not np.shares_memory(part.channels["q"], log.channels["q"])
    part.channels["q"][:] = 0.0
    assert np.all(log.channels["q"][5:10] != 0.0)
    assert log.slice(None, 0.05).num_samples == 3 and log.slice(0.3).num_samples == 5  # 0.30 .. 0.38
    with pytest.raises(LogError, match="contains no samples"):
        log.slice(5.0, 6.0)
    with pytest.raises(LogError, match="must be smaller"):
        log.slice(0.2, 0.1)


def test_subset_keeps_time_and_copies():
    log = _log()
    sub = log.subset(["q"])
    assert list(sub.channels) == ["time", "q"]
    assert not np.shares_memory(sub.channels["q"], log.channels["q"])
    assert sub.meta == log.meta and sub.meta is not log.meta
    assert list(log.subset("x_extra").channels) == ["time", "x_extra"]
    with pytest.raises(LogError, match="'qd'"):
        log.subset(["q", "qd"])


def test_with_channels_leaves_original():
    log = _log()
    new = log.with_channels({"qd": np.zeros((20, 10))}, meta_updates={"notes": "n"})
    assert "qd" in new and "qd" not in log
    assert new.meta["notes"] == "n" and "notes" not in log.meta
    assert not np.shares_memory(new.channels["q"], log.channels["q"])
