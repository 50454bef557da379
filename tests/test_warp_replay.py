"""The windowed Warp replay reproduces the sequential replay: the NumPy backend sample by sample for the
nominal chain, and the unwindowed replay for an effect with memory once the burn-in covers that memory."""

from __future__ import annotations

import numpy as np
import pytest

from legged_tendon.actuator.effects import EffectInstance, get_effect
from legged_tendon.actuator.numpy_chain import chain_step
from legged_tendon.sysid.newton.backend import replay_spec, task_setup
from legged_tendon.sysid.warp_replay import ReplayInputs, WindowedReplay, window_plan

DT = 0.02   # s, one chain evaluation per 50 Hz sample
T = 70      # samples: not a multiple of the windows below (a short last window)
C = 3


@pytest.fixture(scope="module")
def spec():
    return replay_spec(task_setup("biped_jump"), "P")


def _inputs(spec, rng: np.random.Generator) -> ReplayInputs:
    D = spec.D
    t = (np.arange(T) * DT)[:, None]
    f, ph, amp = rng.uniform(0.5, 3.0, (1, D)), rng.uniform(0.0, 2 * np.pi, (1, D)), rng.uniform(0.1, 0.5, (1, D))
    q = amp * np.sin(2 * np.pi * f * t + ph) + np.asarray(spec.q_default)
    qd = amp * 2 * np.pi * f * np.cos(2 * np.pi * f * t + ph)
    target = q + 0.15 * np.sin(2 * np.pi * rng.uniform(1.0, 4.0, (1, D)) * t + ph)
    m_pos = spec.leg_apply(spec.A.T, q) + rng.normal(0.0, 1e-3, (T, D))
    return ReplayInputs(q, qd, target, m_pos, rng.uniform(-5.0, 5.0, (T, D)))


def _numpy_sequential(spec, x: ReplayInputs, strength: np.ndarray) -> np.ndarray:
    out = np.empty((T, C, spec.D))
    prev, ones = np.repeat(x.tau_m[:1], C, axis=0), np.ones((C, 1))
    for k in range(T):
        r = chain_step(spec, ones * x.q[k], ones * x.qd[k], ones * x.actions[k], prev, strength=strength,
                       m_meas=ones * x.m_pos[k])
        prev = out[k] = r["tau_m"]
    return out


def test_window_plan_covers_every_sample_once():
    start, burn = window_plan(10, 4, 3)
    assert start.tolist() == [0, 1, 5] and burn.tolist() == [0, 3, 3]
    start, burn = window_plan(5, 8, 2)
    assert start.tolist() == [0] and burn.tolist() == [0]
    for bad in ((10, 0, 1), (10, 4, -1)):
        with pytest.raises(ValueError, match="window"):
            window_plan(*bad)


@pytest.mark.parametrize("window, burn_in", [(T, 0), (10, 0), (16, 5)])
def test_nominal_chain_matches_numpy_sample_by_sample(spec, device, rng, window, burn_in):
    x = _inputs(spec, rng)
    strength = np.repeat(np.array([0.8, 0.95, 1.1])[:, None], spec.D, axis=1)
    rep = WindowedReplay(spec, x, C, window, burn_in, device=device, dt=DT)
    rep.set_candidates(strength=strength)
    got, want = rep(), _numpy_sequential(spec, x, strength)
    assert got.shape == (T, C, spec.D)
    assert rep.steps == min(window + burn_in, T) and rep.W == -(-T // window)
    scale = float(np.abs(want).max())
    assert scale > 1.0  # the chain produced torques: the comparison is not of zeros
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5 * scale)
    assert not np.allclose(got[:, 0], got[:, 2])  # the candidates differ, and each kept its own strength


def _delay_replay(spec, x, device, window, burn_in, delays):
    eff = get_effect("delay")
    col = spec.joint_names.index("left_knee_pitch")
    dspec = spec.with_effects([EffectInstance(eff, col, np.array([max(delays)]))])
    rep = WindowedReplay(dspec, x, C, window, burn_in, device=device, dt=DT)
    th = np.zeros((C,) + tuple(rep.chain.theta.shape[1:]))
    th[:, 0, 0] = delays
    rep.set_candidates(theta=th)
    return rep(), col


def test_burn_in_rebuilds_an_effects_memory(spec, device, rng):
    """A 40 ms command delay is 2 samples of memory: 2 burn-in samples restore it exactly, none does not."""
    x = _inputs(spec, rng)
    delays = [0.0, 0.02, 0.04]
    whole, col = _delay_replay(spec, x, device, T, 0, delays)
    nominal = _numpy_sequential(spec, x, np.ones((C, spec.D)))
    assert np.abs(whole[:, 2, col] - nominal[:, 2, col]).max() > 1.0  # the delay changes the torque
    enough, _ = _delay_replay(spec, x, device, 10, 2, delays)
    np.testing.assert_allclose(enough, whole, rtol=0, atol=1e-5)
    short, _ = _delay_replay(spec, x, device, 10, 0, delays)
    assert np.abs(short[:, 0] - whole[:, 0]).max() < 1e-5  # no delay: no memory to rebuild
    assert np.abs(short[:, 2] - whole[:, 2]).max() > 1e-2  # 40 ms delay, no burn-in: the window starts wrong


def test_bad_inputs_fail_with_one_line(spec, device, rng):
    x = _inputs(spec, rng)
    with pytest.raises(ValueError, match=r"equal \(T, D\) arrays"):
        ReplayInputs(x.q, x.qd[:-1], x.actions, x.m_pos, x.tau_m)
    with pytest.raises(ValueError, match="candidates"):
        WindowedReplay(spec, x, 0, device=device)
    rep = WindowedReplay(spec, x, C, 10, 2, device=device, dt=DT)
    with pytest.raises(ValueError, match=r"strength: expected shape \(3, 10\)"):
        rep.set_candidates(strength=np.ones((2, spec.D)))
    short = ReplayInputs(x.q[:, :4], x.qd[:, :4], x.actions[:, :4], x.m_pos[:, :4], x.tau_m[:, :4])
    with pytest.raises(ValueError, match="4 joints"):
        WindowedReplay(spec, short, C, device=device)


@pytest.mark.parametrize("window, burn_in", [(T, 0), (16, 5), (7, 3)])
def test_the_device_cost_is_the_weighted_error_of_the_replay(spec, device, rng, window, burn_in):
    """cost() equals sum_t,d weight (tau_m - measured)^2 computed in NumPy from the replay's own (T, C, D)
    output, per candidate; a weight of 0 leaves a sample out; without set_target it refuses."""
    x = _inputs(spec, rng)
    strength = np.repeat(np.array([0.8, 0.95, 1.1])[:, None], spec.D, axis=1)
    rep = WindowedReplay(spec, x, C, window, burn_in, device=device, dt=DT)
    rep.set_candidates(strength=strength)
    with pytest.raises(ValueError, match="set_target"):
        rep.cost()
    out = rep()
    measured = out[:, 1] + rng.normal(0.0, 0.5, (T, spec.D))  # near the middle candidate
    weight = rng.uniform(0.5, 2.0, (T, spec.D))
    weight[::5] = 0.0
    rep.set_target(measured, weight)
    got = rep.cost()
    want = np.einsum("td,tcd->c", weight, (out - measured[:, None, :]) ** 2)
    assert got.shape == (C,) and want.min() > 1.0
    np.testing.assert_allclose(got, want, rtol=2e-5)
    assert int(np.argmin(got)) == 1
    with pytest.raises(ValueError, match=r"measured: expected shape"):
        rep.set_target(measured[:-1])
    with pytest.raises(ValueError, match="weight"):
        rep.set_target(measured, -weight)
