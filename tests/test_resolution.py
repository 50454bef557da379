"""The quantisation step of logged values (sysid.resolution.quantum) and the rounding noise it gives the
replay's channels (output_resolution), against values built on a known lattice."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.sysid.resolution import output_resolution, quantum


@pytest.mark.parametrize("step", [2 * np.pi / 2**14, 2 * np.pi / 2**17, 0.0183, 1e-6])
def test_the_step_of_a_lattice_is_found(step):
    rng = np.random.default_rng(1)
    k = np.cumsum(rng.integers(-3, 4, 5000))            # an encoder count that wanders (gaps of 1-3 steps)
    assert quantum(k * step) == pytest.approx(step, rel=1e-9)
    x = k * step
    x[::97] += 0.5 * step                              # a few values off the lattice (interpolated dropouts)
    assert quantum(x) == pytest.approx(step, rel=1e-9)
    x[rng.choice(x.size, 50)] = np.nan                 # NaN samples are ignored
    assert quantum(x) == pytest.approx(step, rel=1e-9)


def test_values_that_are_not_on_a_lattice_have_no_step():
    rng = np.random.default_rng(2)
    assert quantum(rng.normal(0.0, 1.0, 4000)) == 0.0        # continuous values
    assert quantum(np.full(100, 3.0)) == 0.0                   # one value
    assert quantum(np.array([0.0, 1.0])) == 0.0                # too few values to tell
    assert quantum(np.r_[0.0, 1.0, 1.7, 3.1, 4.05, 6.9]) == 0.0   # gaps that are no multiples of one step


def test_two_roundings_of_one_count_do_not_set_the_step():
    step = 0.01
    k = np.arange(-300, 300)
    x = np.concatenate([k * step, (k * 3 * step) / 3])   # the same counts computed two ways: 1e-18 twins
    assert quantum(x) == pytest.approx(step, rel=1e-9)


def test_the_encoder_error_adds_the_motor_step_and_the_joint_steps_seen_by_the_motor():
    rng = np.random.default_rng(3)
    Lq, Lm = np.array([1e-4, 2e-4, 4e-4]), np.array([3e-3, 1e-3, 0.0])   # the third motor encoder: no lattice
    A_T = np.array([[1.0, 0.0, 0.0], [0.5, 2.0, 0.0], [0.0, -1.0, 3.0]])  # motor i = sum_j A_T[i, j] q_j
    cols = {
        "q": np.cumsum(rng.integers(-2, 3, (3000, 3)), axis=0) * Lq,
        "m_pos": np.c_[np.cumsum(rng.integers(-2, 3, (3000, 2)), axis=0) * Lm[:2], rng.normal(0, 1, 3000)],
        "tau_m": np.cumsum(rng.integers(-2, 3, (3000, 3)), axis=0) * 0.05,
    }
    res = output_resolution(cols, ["enc_err", "tau_m", "tau_j"], lambda q: q @ A_T.T)
    want = np.sqrt((Lm**2 + (A_T**2) @ Lq**2) / 12.0)
    np.testing.assert_allclose(res["enc_err"], want, rtol=1e-9)
    np.testing.assert_allclose(res["tau_m"], 0.05 / np.sqrt(12.0), rtol=1e-9)
    assert "tau_j" not in res                                               # not logged
