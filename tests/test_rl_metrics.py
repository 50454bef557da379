"""jump_metrics on a synthetic rollout with hand-placed flights, tilts, over-bound torques and power
peaks; every expected number is worked out by hand below (dt = 0.02 s, warm-up 0.5 s = 25 steps,
upright window 0.5 s = 25 steps, minimum flight 0.04 s = 2 steps)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from legged_tendon.rl.metrics import format_metrics, jump_metrics
from legged_tendon.rl.rollout import Rollout

DT = 0.02
T, N, D = 200, 2, 10
STAND = 0.8  # m
G = 9.81
SAFE = 10.0  # N*m, tau_j_safe everywhere
TAU = 5.0  # N*m, baseline |tau_j|
WARM = 25

# (env, first airborne step, end step (exclusive), apex gain m): the counted flights
FLIGHTS = [(0, 50, 70, 0.12), (0, 120, 130, 0.05), (1, 60, 80, 0.20)]
# not counted: env 0 airborne across the end of the warm-up (starts the cut segment airborne),
# env 1 airborne for one step (0.02 s < 0.04 s)
IGNORED = [(0, 20, 35, 0.30), (1, 150, 151, 0.30)]
DONE_STEP = 180  # env 1 falls (terminated) here


def quat_roll(angle: float) -> np.ndarray:
    return np.array([math.sin(angle / 2), 0.0, 0.0, math.cos(angle / 2)])


def make_rollout() -> Rollout:
    z = np.full((T, N), STAND)
    contact = np.ones((T, N, 2))
    foot_z = np.zeros((T, N, 2))
    for e, a, b, apex in FLIGHTS + IGNORED:
        contact[a:b, e] = 0.0
        mid = a + (b - a) // 2
        t = (np.arange(a, b) - mid) * DT
        z[a:b, e] = STAND + apex - 0.5 * G * t**2  # ballistic: apex exactly at step `mid`
        foot_z[a:b, e, 0] = 0.02 + (z[a:b, e] - STAND)
        foot_z[a:b, e, 1] = 0.03 + (z[a:b, e] - STAND)
    base_pos = np.zeros((T, N, 3))
    base_pos[..., 2] = z
    quat = np.tile(quat_roll(0.0), (T, N, 1))
    quat[85:90, 1] = quat_roll(0.8)  # env 1 tips over 0.5 rad inside its landing window [80, 105)
    tau_j = np.full((T, N, D), TAU)
    qd = np.ones((T, N, D))
    # over-bound samples (|tau_j| > SAFE)
    tau_j[100, 0, 3] = 12.0
    qd[100, 0, 3] = 20.0           # env 0 peak power 12 * 20 = 240 W
    tau_j[101, 0, :5] = 11.0       # 5 more over-bound samples in env 0
    tau_j[50, 1, 7] = -11.0        # env 1: 1 over-bound sample (sign does not matter)
    tau_j[DONE_STEP, 1, 2] = 15.0  # on the reset sample: counted per env, dropped from the "_all" share
    tau_j[30, 1, 4] = -8.0
    qd[30, 1, 4] = 25.0            # env 1 peak power 8 * 25 = 200 W (under the bound)
    done = np.zeros((T, N), dtype=bool)
    done[DONE_STEP, 1] = True
    channels = {
        "base_pos": base_pos, "base_quat": quat, "contact": contact, "x_foot_z": foot_z,
        "tau_j": tau_j, "tau_j_safe": np.full((T, N, D), SAFE), "qd": qd,
        "tau_cmd": np.zeros((T, N, D)), "tau_m_bound": np.full((T, N, D), 50.0),
    }
    return Rollout(channels, done, done.copy(), None, DT, STAND)


@pytest.fixture(scope="module")
def metrics() -> dict[str, float]:
    return jump_metrics(make_rollout())


def test_apex_gain(metrics):
    env0, env1 = (0.12 + 0.05) / 2, 0.20
    assert metrics["apex_gain"] == pytest.approx((env0 + env1) / 2, abs=1e-9)
    assert metrics["apex_gain_std"] == pytest.approx(abs(env0 - env1) / 2, abs=1e-9)


def test_flight_time(metrics):
    env0, env1 = (20 + 10) / 2 * DT, 20 * DT  # 0.3 s, 0.4 s
    assert metrics["flight_time"] == pytest.approx(0.35, abs=1e-9)
    assert metrics["flight_time"] == pytest.approx((env0 + env1) / 2, abs=1e-9)
    assert metrics["flight_time_std"] == pytest.approx(0.05, abs=1e-9)


def test_jump_rate_and_clearance(metrics):
    # env 0: 2 jumps in (200 - 25) steps; env 1: 1 jump in (181 - 25) steps (its second episode,
    # steps 181..199, is shorter than the warm-up and is skipped)
    rate0, rate1 = 2 / (175 * DT), 1 / (156 * DT)
    assert metrics["jumps_per_s"] == pytest.approx((rate0 + rate1) / 2, rel=1e-9)
    clear0, clear1 = ((0.02 + 0.12) + (0.02 + 0.05)) / 2, 0.02 + 0.20  # lower foot's max height
    assert metrics["foot_clearance"] == pytest.approx((clear0 + clear1) / 2, abs=1e-9)


def test_landing_success(metrics):
    # env 0 lands twice upright (windows [70, 95) and [130, 155)); env 1 tilts 0.8 rad in [85, 90)
    assert metrics["landings"] == 3.0
    assert metrics["landing_success"] == pytest.approx(2 / 3, abs=1e-12)
    assert metrics["falls"] == 1.0


def test_over_bound_share(metrics):
    env0, env1 = 6 / (T * D), 2 / (T * D)
    assert metrics["over_bound_share"] == pytest.approx((env0 + env1) / 2, abs=1e-12)
    assert metrics["over_bound_share_std"] == pytest.approx(abs(env0 - env1) / 2, abs=1e-12)
    valid = T * N * D - D  # env 1's reset sample (all joints) is dropped
    assert metrics["over_bound_share_all"] == pytest.approx(7 / valid, abs=1e-12)


def test_peak_power(metrics):
    assert metrics["peak_joint_power"] == pytest.approx((240.0 + 200.0) / 2, abs=1e-9)
    assert metrics["peak_joint_power_std"] == pytest.approx(20.0, abs=1e-9)


def test_attitude_and_overshoot(metrics):
    roll_rms1 = math.sqrt(5 * 0.8**2 / T)
    assert metrics["roll_rms"] == pytest.approx(roll_rms1 / 2, abs=1e-6)
    assert metrics["pitch_rms"] == pytest.approx(0.0, abs=1e-6)
    assert metrics["torque_overshoot"] == 0.0  # commands all under the motor bound


def test_torque_overshoot_counts_command_above_bound():
    ro = make_rollout()
    ro.channels["tau_cmd"][10, 0, 0] = 70.0  # 20 N*m above the 50 N*m motor bound
    m = jump_metrics(ro)
    assert m["torque_overshoot"] == pytest.approx((20.0 / (T * D) + 0.0) / 2, abs=1e-12)


def test_interval_bounds_use_both_ends():
    """With the lower ends recorded (the four-quadrant DC line gives intervals that need not contain 0) a
    sample is over the safe bound when tau_j is outside [tau_j_safe_lo, tau_j_safe], and the overshoot is the
    command's distance outside [tau_m_bound_lo, tau_m_bound]. Without them the bounds are symmetric."""
    ro = make_rollout()
    c = ro.channels
    base = jump_metrics(ro)
    # every sample's safe interval [-20, 10]: the baseline tau_j = 5 stays inside, the hand-placed -11 (env 1)
    # and -8 are now inside too, 11 / 12 / 15 stay over
    c["tau_j_safe_lo"] = np.full((T, N, D), -20.0)
    m = jump_metrics(ro)
    assert m["over_bound_share"] == pytest.approx((6 / (T * D) + 1 / (T * D)) / 2, abs=1e-12)
    assert base["over_bound_share"] == pytest.approx((6 / (T * D) + 2 / (T * D)) / 2, abs=1e-12)
    # a one-sided interval [6, 10]: every baseline sample (5 N*m) is now under its lower end
    c["tau_j_safe_lo"] = np.full((T, N, D), 6.0)
    m = jump_metrics(ro)
    under = (c["tau_j"] < 6.0 - 1e-6) | (c["tau_j"] > SAFE + 1e-6)
    assert m["over_bound_share"] == pytest.approx(under.mean(axis=(0, 2)).mean(), abs=1e-12)
    assert m["over_bound_share"] > 0.9
    # motor interval [-80, -30]: a zero command is 30 N*m above it, -100 is 20 N*m below it
    c["tau_m_bound_lo"] = np.full((T, N, D), -80.0)
    c["tau_m_bound"] = np.full((T, N, D), -30.0)
    c["tau_cmd"][10, 0, 0] = -100.0
    m = jump_metrics(ro)
    env0 = (30.0 * (T * D - 1) + 20.0) / (T * D)
    assert m["torque_overshoot"] == pytest.approx((env0 + 30.0) / 2, rel=1e-12)


def test_no_flight_gives_zeros():
    ro = make_rollout()
    ro.channels["contact"][:] = 1.0
    m = jump_metrics(ro)
    assert (m["apex_gain"], m["flight_time"], m["jumps_per_s"], m["landings"], m["landing_success"]) == (0, 0, 0, 0, 0)


def test_format_metrics_lists_every_label(metrics):
    text = format_metrics(metrics)
    assert "apex base-height gain" in text and "landings upright" in text
    apex_row = next(r for r in text.splitlines() if r.startswith("apex base-height gain"))
    assert "0.1425" in apex_row and apex_row.endswith(" m")
