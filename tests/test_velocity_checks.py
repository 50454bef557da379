"""Velocities logged in deg/s, rpm, another scale or with the opposite sign are named; correct ones are not."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements import LogError
from legged_tendon.sysid.data import prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate
from legged_tendon.sysid.velocity_checks import velocity_slopes, velocity_warnings


@pytest.fixture(scope="module")
def log(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=4.0, rate_hz=250.0), seed=5)
    return generate(params, load_robot_params(ROBOT_TOML), [], cfg)


def _vel_warnings(log, params, **changes) -> list[str]:
    w = prepare(log.with_channels(changes) if changes else log, params, source="run.csv").warnings
    return [x for x in w if "d/dt" in x or "dq/dt" in x or "dm_pos/dt" in x]


def test_slope_of_a_scaled_sine_is_its_scale():
    """q = 0.3 sin(2 pi 2 t): the analytic rate times c has slope c; central differences at 500 Hz are exact to 0.1 %."""
    t = np.arange(2000) / 500.0
    q = 0.3 * np.sin(2 * np.pi * 2.0 * t)[:, None] * np.ones((1, 3))
    qd = 0.3 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * t)[:, None] * np.array([[1.0, 57.29578, -1.0]])
    slopes = velocity_slopes(t, q, qd)
    assert [j for j, _, _ in slopes] == [0, 1, 2]
    np.testing.assert_allclose([s for _, s, _ in slopes], [1.0, 57.29578, -1.0], rtol=2e-3)
    assert all(r2 > 0.999 for _, _, r2 in slopes)
    assert velocity_slopes(t, np.zeros((2000, 1)), np.zeros((2000, 1))) == []  # no motion: no verdict


def test_a_gap_does_not_count_as_a_velocity(params):
    """Rows cut out of the log: the difference across the hole is divided by its own time step, so the slope
    stays 1."""
    t = np.arange(2000) / 500.0
    q = np.sin(2 * np.pi * t)[:, None]
    qd = 2 * np.pi * np.cos(2 * np.pi * t)[:, None]
    keep = np.ones(2000, dtype=bool)
    keep[500:700] = False  # 0.4 s missing
    (row,) = velocity_slopes(t[keep], q[keep], qd[keep])
    assert abs(row[1] - 1.0) < 1e-3


def test_correct_velocities_give_no_warning(log, params):
    assert _vel_warnings(log, params) == []


@pytest.mark.parametrize("factor, what", [(60.0 / (2 * np.pi), "logged in rpm"), (3.0, "another unit or scale")])
def test_qd_in_another_unit_is_named_for_every_joint(log, params, factor, what):
    (w,) = _vel_warnings(log, params, qd=log["qd"] * factor)
    assert w.startswith("run.csv: qd of every joint is ") and what in w and "bound is recomputed" in w


def test_qd_in_degrees_per_second(log, params):
    """This log's fast joints reach 210 deg/s, which the schema's range check already rejects; the slope check names
    the unit where the motion is slower (called directly here, past the range check)."""
    with pytest.raises(LogError, match="degrees/s given instead of rad/s"):
        prepare(log.with_channels({"qd": np.degrees(log["qd"])}), params)
    (w,) = velocity_warnings(log.with_channels({"qd": np.degrees(log["qd"])}), "run.csv")
    assert w.startswith("run.csv: qd of every joint is 5") and "logged in deg/s" in w


def test_a_flipped_velocity_sign_and_m_vel_in_degrees(log, params):
    j = log.joint_names.index("left_hip_roll")
    qd = log["qd"].copy()
    qd[:, j] *= -1.0
    (w,) = _vel_warnings(log, params, qd=qd)
    assert w.startswith("run.csv: qd of left_hip_roll is -") and "sign convention opposite" in w
    (w,) = _vel_warnings(log, params, m_vel=np.degrees(log["m_vel"]))
    assert w.startswith("run.csv: m_vel of every joint") and "deg/s" in w and "bound" not in w
