"""Quaternion resampling (MCAP streams onto the base stamps): spherical interpolation, worked out by hand."""

from __future__ import annotations

import math

import numpy as np

from legged_tendon.measurements.resample import interpolate


def _yaw(a: float) -> list[float]:
    return [0.0, 0.0, math.sin(a / 2), math.cos(a / 2)]  # x, y, z, w


def test_slerp_turns_at_a_constant_rate_and_keeps_unit_norm():
    # 0 -> 120 degrees of yaw in 1 s: at t = 0.25 s a slerp is at 30 degrees exactly (a normalised lerp is not)
    q = np.array([_yaw(0.0), _yaw(2 * math.pi / 3)])
    out = interpolate(np.array([0.0, 1.0]), q, np.array([0.0, 0.25, 0.5, 1.0]), "linear", quaternion=True)
    np.testing.assert_allclose(out, [_yaw(0.0), _yaw(math.pi / 6), _yaw(math.pi / 3), _yaw(2 * math.pi / 3)],
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)


def test_sign_flipped_samples_take_the_short_way_with_continuous_signs():
    # the second sample is -q (the same rotation as yaw 20 deg): no turn through 180 degrees, no sign jump
    a = math.radians(20.0)
    q = np.array([_yaw(0.0), [-v for v in _yaw(a)], _yaw(2 * a)])
    out = interpolate(np.array([0.0, 1.0, 2.0]), q, np.array([0.5, 1.5]), "linear", quaternion=True)
    np.testing.assert_allclose(out, [_yaw(a / 2), _yaw(1.5 * a)], atol=1e-12)


def test_plain_columns_are_interpolated_linearly():
    out = interpolate(np.array([0.0, 2.0]), np.array([[0.0, 10.0], [2.0, 30.0]]), np.array([0.5]), "linear")
    np.testing.assert_allclose(out, [[0.5, 15.0]])
