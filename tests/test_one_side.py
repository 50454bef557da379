"""Logs that measure one side of the transmission only (motor encoders only, or joint encoders only).

The expected joint and motor angles are computed here with ``numpy.linalg.solve`` on the parameter file's
torque map (theta_m = A^T q per leg), not with the transmission functions the workbench uses.
"""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements import Log, LogError, write_log
from legged_tendon.sysid.compare import compare
from legged_tendon.sysid.data import prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate
from legged_tendon.sysid.one_side import complete_sides
from legged_tendon.sysid.replay import ActuatorBackend
from legged_tendon.sysid.report import read_replay_log


@pytest.fixture(scope="module")
def log(params):
    return generate(params, load_robot_params(), [], GeneratorConfig(excitation=ExcitationConfig(duration=4.0), seed=2,
                                                                 elastic="none"))


def _without(log: Log, *names: str) -> Log:
    return Log({k: v for k, v in log.channels.items() if k not in names}, log.meta)


def _legs(params) -> np.ndarray:
    A = np.asarray(params.torque_map(), dtype=float)
    return A if A.ndim == 3 else np.stack([A, A])


def _q_from_motors(m: np.ndarray, params) -> np.ndarray:
    """q = A^-T theta_m, leg by leg, by a linear solve."""
    A, M = _legs(params), params.joints_per_leg
    return np.concatenate([np.linalg.solve(A[leg].T, m[:, leg * M:(leg + 1) * M].T).T for leg in range(len(A))], axis=1)


def test_motor_only_log_gets_q_and_qd_through_the_transmission(params, log):
    src = _without(log, "q", "qd")
    out, notes, derived = complete_sides(src, params.torque_map(), 2, "run")
    assert derived == {"q", "qd"}
    np.testing.assert_allclose(out["q"], _q_from_motors(log["m_pos"], params), atol=1e-12)
    np.testing.assert_allclose(out["qd"], _q_from_motors(log["m_vel"], params), atol=1e-12)
    # elastic="none": the motor encoders see no tendon stretch, so the derived q is the logged q up to rounding
    assert np.max(np.abs(out["q"] - log["q"])) < 1e-2
    assert len(notes) == 1 and "no joint angles (q)" in notes[0] and "enc_err is not compared" in notes[0]


def test_joint_only_log_gets_m_pos(params, log):
    out, notes, derived = complete_sides(_without(log, "m_pos", "m_vel"), params.torque_map(), 2, "run")
    assert derived == {"m_pos"}
    A, M = _legs(params), params.joints_per_leg
    want = np.concatenate([log["q"][:, leg * M:(leg + 1) * M] @ A[leg] for leg in range(2)], axis=1)
    np.testing.assert_allclose(out["m_pos"], want, atol=1e-12)
    assert "no motor angles (m_pos)" in notes[0]


def test_missing_velocity_is_differentiated(params, log):
    src = _without(log, "qd", "m_vel")
    out, notes, derived = complete_sides(src, params.torque_map(), 2, "run")
    assert derived == {"qd"}
    t, q = log.time, log["q"]
    mid = (q[2:] - q[:-2]) / (t[2:] - t[:-2])[:, None]  # central differences at the interior samples
    np.testing.assert_allclose(out["qd"][1:-1], mid, rtol=1e-9, atol=1e-12)
    assert "differentiated" in notes[0]


def test_full_log_is_left_alone(params, log):
    out, notes, derived = complete_sides(log, params.torque_map(), 2, "run")
    assert out is log and notes == () and derived == frozenset()


def test_neither_side_is_one_line_error(params, log, tmp_path):
    with pytest.raises(LogError, match="needs the joint angles 'q' or the motor angles 'm_pos'") as exc:
        prepare(_without(log, "q", "qd", "m_pos", "m_vel"), params)
    assert "\n" not in str(exc.value)
    p = write_log(_without(log, "q", "m_pos"), tmp_path / "neither.csv")
    with pytest.raises(LogError, match="neither is in the log"):
        read_replay_log(p)


@pytest.mark.parametrize("drop, note", [(("q", "qd"), "no joint angles"), (("m_pos", "m_vel"), "no motor angles")])
def test_one_side_replay_drops_enc_err_and_warns(params, log, drop, note):
    full = prepare(log, params)
    one = prepare(_without(log, *drop), params)
    assert "enc_err" in full.measured and "enc_err" not in one.measured
    assert set(one.measured) == set(full.measured) - {"enc_err"}
    assert any(note in w for w in one.warnings)


def test_motor_only_log_fits_like_the_full_log(params, log, tmp_path):
    """The held-out torque fit from the motor encoders alone is within a point of the full log's."""
    p = write_log(_without(log, "q", "qd"), tmp_path / "motors.csv")
    backend = ActuatorBackend(params, ())
    full, one = compare(log, backend), compare(read_replay_log(p), backend)
    for ch in ("tau_m", "tau_j"):
        a, b = full.fit(ch), one.fit(ch)
        assert b > 50.0 and abs(a - b) < 1.0, (ch, a, b)


def test_position_controlled_log_without_tau_cmd_gets_a_hint(params, log, tmp_path):
    with pytest.raises(LogError, match=r"needs the commanded motor torque 'tau_cmd'.*position targets \(q_target") as exc:
        prepare(_without(log, "tau_cmd").with_channels({"q_target": log["q"]}), params)
    assert "\n" not in str(exc.value) and "--backend newton" in str(exc.value)
    p = write_log(_without(log, "tau_cmd"), tmp_path / "no_cmd.csv")
    with pytest.raises(LogError, match="missing required channel 'tau_cmd'"):  # no targets: the plain message
        read_replay_log(p)


def test_a_derived_channels_error_names_where_it_came_from(params, log):
    """Motor angles in degrees: the q computed from them fails the radian check, and the error says q was not logged."""
    bad = _without(log, "q", "qd").with_channels({"m_pos": np.degrees(log["m_pos"])})
    with pytest.raises(LogError, match=r"channel 'q' \(not logged: A\^-T m_pos\) .*degrees given instead of radians"):
        prepare(bad, params)
