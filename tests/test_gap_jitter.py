"""Gap detection under time-stamp jitter: a late stamp is not a gap, a missing sample, a pause or a clock jump
is. Every time axis is built with NumPy and its gaps are known by construction: deleting sample k of a
uniform grid makes a gap at the index the next sample gets, k - (number of samples deleted before k)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROBOT_TOML

from legged_tendon.assets.robot_params import load_robot_params
from legged_tendon.measurements.gaps import describe_gaps, gap_starts, gaps_before
from legged_tendon.sysid.data import prepare
from legged_tendon.sysid.excitation import ExcitationConfig
from legged_tendon.sysid.generate import GeneratorConfig, generate

RATE = 500.0  # Hz, the metadata's rate
P = 1.0 / RATE  # s
T = 2000  # samples: 4 s, as the audit's logs
SEEDS = range(8)


def _grid(n: int = T, rate: float = RATE) -> np.ndarray:
    return np.arange(n) / rate


def _jittered(seed: int, share: float, n: int = T, rate: float = RATE) -> np.ndarray:
    """The grid with every stamp moved by a uniform +-``share`` of P (no sample missing)."""
    return _grid(n, rate) + np.random.default_rng(seed).uniform(-share, share, n) * P


def _delete(t: np.ndarray, drop: list[int]) -> tuple[np.ndarray, list[int]]:
    """(``t`` without samples ``drop``, the gap indices by construction: one per run of consecutive deleted
    samples, at the new index of the sample after the run)."""
    drop = sorted(drop)
    runs = [k for i, k in enumerate(drop) if i == 0 or drop[i - 1] != k - 1]  # first sample of each run
    return np.delete(t, drop), [k - sum(d < k for d in drop) for k in runs]


def test_a_late_stamp_is_not_a_gap_but_a_shifted_clock_is():
    t = _grid(20)
    late = t.copy()
    late[8] += 0.6 * P  # steps of 1.6 P and 0.4 P: the stamp was late, the sample is there
    assert np.diff(late)[7] > 1.5 * P and gap_starts(late, RATE).size == 0
    later = t.copy()
    later[8] += 0.9 * P  # 1.9 P then 0.1 P
    assert gap_starts(later, RATE).size == 0
    shifted = t.copy()
    shifted[8:] += 0.6 * P  # 1.6 P and the clock stays 0.6 P later: a gap
    assert gap_starts(shifted, RATE).tolist() == [8]


def test_a_late_stamp_next_to_a_pause_is_not_a_second_gap():
    t = _grid()
    t[500] += 0.6 * P  # a late stamp (1.6 P, then 0.4 P) ...
    t[502:] += 0.5  # ... two samples before a pause of 0.5 s
    assert gap_starts(t, RATE).tolist() == [502]
    t = _grid()
    t[500:] += 0.5  # a pause ...
    t[503] += 0.6 * P  # ... and a late stamp three samples after it
    assert gap_starts(t, RATE).tolist() == [500]


def test_a_missing_sample_between_jittered_stamps_is_one_gap():
    """Both long steps around an early stamp see the clock shifted when their windows overlap; the gap is
    the longer one, and the other, with its window stopping there, is not one."""
    t, expected = _delete(_grid(), [1000])
    c = expected[0]
    t[c - 6: c - 1] += 0.3 * P  # five late stamps before the gap
    t[c] -= 0.3 * P  # the first sample after it early: a step of 1.7 P ...
    t[c + 1] += 0.3 * P  # ... and the next late: a step of 1.6 P
    assert np.round(np.diff(t)[c - 1: c + 1] / P, 9).tolist() == [1.7, 1.6]
    assert gap_starts(t, RATE).tolist() == [c]


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("rate", [RATE, 498.7, 480.0])  # the logger's real rate; the metadata says 500 Hz
def test_stamp_jitter_of_30_percent_is_no_gap(seed, rate):
    t = _jittered(seed, 0.3, rate=rate)
    assert (np.diff(t) > 1.5 * P).sum() >= 10  # the old rule saw gaps here
    assert gap_starts(t, RATE).tolist() == []
    assert gaps_before(t, RATE).tolist() == [0] * T


@pytest.mark.parametrize("k", [1, 2, 6, 700, T - 3, T - 2])  # at the log's ends too
def test_one_missing_sample_is_a_gap(k):
    t, expected = _delete(_grid(), [k])
    assert expected == [k]
    assert gap_starts(t, RATE).tolist() == expected


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("rate", [RATE, 498.7])
def test_one_missing_sample_is_a_gap_under_20_percent_jitter(seed, rate):
    rng = np.random.default_rng(100 + seed)
    drop = [1, int(rng.integers(10, T - 10)), T - 2]  # the first step, one inside, the last step
    t, expected = _delete(_jittered(seed, 0.2, rate=rate), drop)
    assert gap_starts(t, RATE).tolist() == expected


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("drop", [[900, 902], [900, 902, 904], [900, 901, 903], [900, 901, 902, 910, 915]])
def test_gaps_close_together_are_each_found(seed, drop):
    t, expected = _delete(_jittered(seed, 0.2), drop)
    assert gap_starts(t, RATE).tolist() == expected
    count = np.zeros(t.size, dtype=int)
    count[expected] = 1
    assert gaps_before(t, RATE).tolist() == np.cumsum(count).tolist()


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("jump", [3600.0, 0.5])  # a clock jump, a logger pause (s)
def test_a_pause_or_clock_jump_under_30_percent_jitter_is_one_gap(seed, jump):
    t = _jittered(seed, 0.3)
    t[1200:] += jump
    t[1203:] += 0.5  # and a second pause three samples later
    assert gap_starts(t, RATE).tolist() == [1200, 1203]
    assert describe_gaps(t, gap_starts(t, RATE)).startswith("2 gap(s) in time (longest")


def test_a_missing_sample_next_to_a_pause_and_at_the_start():
    t, expected = _delete(_grid(), [1, 500, 502])
    t[expected[1]:] += 0.5  # the pause where sample 500 is missing
    assert expected == [1, 499, 500]
    assert gap_starts(t, RATE).tolist() == expected


def test_jitter_leaves_every_sample_in_the_fit(params):
    """The audit's log: 4 s at 500 Hz with +-30 % stamp jitter had 30 gaps and 61 % of its samples left out."""
    cfg = GeneratorConfig(excitation=ExcitationConfig(duration=4.0, rate_hz=RATE), seed=3)
    log = generate(params, load_robot_params(ROBOT_TOML), [], cfg)
    t = log.time + np.random.default_rng(0).uniform(-0.3, 0.3, log.num_samples) * P
    assert (np.diff(t) > 1.5 * P).sum() >= 10
    data = prepare(log.with_channels({"time": t}), params)
    assert np.array_equal(data.valid, prepare(log, params).valid)
    assert not any("gap" in w for w in data.warnings)
