"""Isolated sensor glitches are found and blanked, encoder wraps unwrapped; real signal is left alone."""

from __future__ import annotations

import numpy as np

from legged_tendon.measurements import Log
from legged_tendon.measurements.clean import clean_log
from legged_tendon.measurements.spikes import blank_spikes, find_spikes, unwrap_encoders

RATE = 500.0


def _signal(T: int = 2000, seed: int = 0) -> np.ndarray:
    t = np.arange(T) / RATE
    rng = np.random.default_rng(seed)
    return 0.6 * np.sin(2 * np.pi * 1.3 * t) + 0.2 * np.sin(2 * np.pi * 4.1 * t) + 0.003 * rng.standard_normal(T)


def test_single_and_double_sample_glitches_are_found_exactly():
    x = _signal()
    x[700] += 0.5  # 0.5 rad on a signal of 1.6 rad range: one sample
    x[1300:1302] = -40.0  # a two-sample burst
    assert np.flatnonzero(find_spikes(x)).tolist() == [700, 1300, 1301]
    y = np.full(500, 3.0)
    y[123] = 1e4  # a dead-flat channel with one wrong value
    assert np.flatnonzero(find_spikes(y)).tolist() == [123]


def test_steps_ramps_impacts_and_noise_are_not_spikes():
    x = _signal()
    assert not find_spikes(x).any()
    step = np.where(np.arange(2000) < 1000, 0.0, 30.0) + 0.1 * np.random.default_rng(1).standard_normal(2000)
    assert not find_spikes(step).any()  # a landing: the torque jumps and stays
    pulse = _signal()
    pulse[900:903] += 5.0  # a 3-sample pulse (6 ms at 500 Hz) is signal, longer than a glitch
    assert not find_spikes(pulse).any()
    noisy = np.random.default_rng(2).standard_cauchy(2000)  # heavy tails everywhere: more than 1 % would count
    assert not find_spikes(noisy).any()
    assert not find_spikes(np.array([0.0, 1e6, 0.0])).any()  # too short to judge


def test_blank_spikes_sets_nan_only_there_and_says_where():
    T = 1000
    q = np.stack([_signal(T, 3), _signal(T, 4)], axis=1)
    tau = np.stack([10 * _signal(T, 5), 10 * _signal(T, 6)], axis=1)
    tau[400, 1] = 1e4
    lg = Log({"time": np.arange(T) / RATE, "q": q, "tau_j": tau, "contact": np.zeros((T, 2))},
             {"robot": "x", "rate_hz": RATE, "joint_names": ["a", "b"]})
    out, msg = blank_spikes(lg, "run.csv")
    assert np.isnan(out["tau_j"][400, 1]) and np.isnan(out["tau_j"]).sum() == 1
    assert np.array_equal(out["q"], q) and lg["tau_j"][400, 1] == 1e4  # the input is not modified
    assert msg.startswith("run.csv: 1 isolated spike(s)") and "tau_j of b = 1e+04 N*m at t = 0.8 s" in msg
    good = Log({**lg.channels, "tau_j": 10 * np.stack([_signal(T, 5)] * 2, 1)}, lg.meta)
    clean, none = blank_spikes(good)
    assert none is None and clean is good
    c = clean_log(lg, "run.csv")  # the shared path: blanked, then filled and its row masked
    assert c.dropped.tolist().count(True) == 1 and c.dropped[400] and np.isfinite(c.log["tau_j"]).all()
    assert abs(c.log["tau_j"][400, 1] - 0.5 * (tau[399, 1] + tau[401, 1])) < 1e-12


def test_a_single_turn_encoder_is_unwrapped_and_a_multi_turn_one_is_not():
    T = 1000
    true = np.linspace(-2.0, 10.0, T)  # a motor passing the end of the turn at pi and at 3 pi
    wrapped = (true + np.pi) % (2 * np.pi) - np.pi
    multi = np.stack([true, 0.5 * np.sin(np.arange(T) / 50.0)], axis=1)
    lg = Log({"time": np.arange(T) / RATE, "m_pos": np.stack([wrapped, multi[:, 1]], axis=1)},
             {"robot": "x", "rate_hz": RATE, "joint_names": ["a", "b"]})
    out, note = unwrap_encoders(lg, "run.csv")
    assert np.allclose(out["m_pos"][:, 0], true) and np.array_equal(out["m_pos"][:, 1], multi[:, 1])
    assert note == "run.csv: single-turn encoder reading(s) that wrap at one turn, unwrapped: m_pos of a (2 wrap(s))"
    mlog = Log({**lg.channels, "m_pos": multi}, lg.meta)
    same, none = unwrap_encoders(mlog)
    assert none is None and same is mlog
    glitch = _signal(T) + 1.0  # one sample read as 6 rad inside [0, 2 pi]: a spike, not a wrap
    glitch[500] = 6.0
    _, none2 = unwrap_encoders(Log({"time": lg.time, "m_pos": np.stack([glitch, glitch], 1)}, lg.meta))
    assert none2 is None
    assert find_spikes(glitch)[500]


def test_a_jump_that_decays_is_signal_not_a_glitch():
    x = 0.01 * np.random.default_rng(7).standard_normal(1000)
    for k in range(30):  # a filtered velocity after an impact: -19, -8.7, -4.0, ... rad/s
        x[500 + k] += -19.0 * 0.46 ** k
    assert not find_spikes(x).any()
    x[800] = 15.0  # a glitch beside it is still found
    assert np.flatnonzero(find_spikes(x)).tolist() == [800]
