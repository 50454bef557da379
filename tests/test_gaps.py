"""Gaps in a log's time axis (dropped samples, a logger pause): found, said, and left out of the fits."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements.gaps import describe_gaps, gap_starts, gaps_before
from legged_tendon.sysid.data import ReplayConfig, prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate

RATE = 500.0


def test_a_step_over_one_and_a_half_periods_is_a_gap():
    t = np.arange(10) / RATE
    assert gap_starts(t, RATE).size == 0
    jitter = t.copy()
    jitter[4:] += 0.4 / RATE  # one step of 1.4 periods: jitter, not a gap
    assert gap_starts(jitter, RATE).size == 0
    gapped = t.copy()
    gapped[4:] += 0.6 / RATE
    gapped[7:] += 1.0
    assert gap_starts(gapped, RATE).tolist() == [4, 7]
    assert gaps_before(gapped, RATE).tolist() == [0, 0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert describe_gaps(gapped, gap_starts(gapped, RATE)) == "2 gap(s) in time (longest 1.002 s, after t = 0.0132 s)"
    assert gap_starts(t[:1], RATE).size == 0


@pytest.fixture(scope="module")
def log(params):
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=4.0, rate_hz=RATE), seed=3)
    return generate(params, load_robot_params(ROBOT_TOML), [], cfg)


def _with_gap(log, i0: int, seconds: float):
    t = log.time.copy()
    t[i0:] += seconds
    return log.with_channels({"time": t})


@pytest.mark.parametrize("velocity, before", [("offline", 5), ("logged", 0)])
def test_samples_around_a_gap_are_left_out_and_the_log_says_so(log, params, velocity, before):
    i0 = 1000
    cfg = ReplayConfig(velocity=velocity, sg_window_s=0.02, gap_settle_s=0.1)
    plain = prepare(log, params, cfg)
    gapped = prepare(_with_gap(log, i0, 0.5), params, cfg)
    after = 50  # 0.1 s at 500 Hz
    cut = np.zeros(log.num_samples, dtype=bool)
    cut[i0 - before: i0 + after] = True
    assert np.array_equal(gapped.valid, plain.valid & ~cut)
    assert not any("gap" in w for w in plain.warnings)
    (w,) = [w for w in gapped.warnings if "gap" in w]
    assert "1 gap(s) in time (longest 0.502 s" in w and f"{before + after} samples" in w
    assert not (gapped.train & cut).any() and not (gapped.held & cut).any()


def test_jitter_leaves_every_sample_in(log, params):
    t = log.time.copy()
    t[::7] += 0.3 / RATE  # steps of 0.7 and 1.3 periods
    data = prepare(log.with_channels({"time": t}), params)
    assert np.array_equal(data.valid, prepare(log, params).valid)
    assert not any("gap" in w for w in data.warnings)


def test_settle_time_is_checked():
    with pytest.raises(ValueError, match="gap_settle_s"):
        ReplayConfig(gap_settle_s=-0.1)
