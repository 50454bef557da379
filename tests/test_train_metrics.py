"""The paper's training metrics (tensorboard): values worked out by hand on tiny states."""

from __future__ import annotations

import pytest
import torch

from legged_tendon.envs.base.train_metrics import EMA_RATE, TrainMetrics


def _act(tau_j, lo, hi, cmd, m_lo, m_hi):
    t = lambda x: torch.tensor(x, dtype=torch.float32)
    return {"tau_j": t(tau_j), "tau_j_safe_lo": t(lo), "tau_j_safe": t(hi), "tau_cmd": t(cmd),
            "tau_m_bound_lo": t(m_lo), "tau_m_bound": t(m_hi)}


def test_first_step_values_by_hand():
    m = TrainMetrics(2, "cpu")
    # 2 envs x 2 joints: one sample above hi (5 > 4), one below lo (-7 < -6): 2 of 4 outside
    act = _act([[5.0, 0.0], [-7.0, 1.0]], [[-4.0, -4.0], [-6.0, -6.0]], [[4.0, 4.0], [6.0, 6.0]],
               # commands: 12 over hi=10 by 2; -1 inside; -13 under lo=-10 by 3; 0 inside -> mean 5/4
               [[12.0, -1.0], [-13.0, 0.0]], [[-10.0, -10.0], [-10.0, -10.0]], [[10.0, 10.0], [10.0, 10.0]])
    m.update(act, torch.tensor([0.1, 0.3]), torch.tensor([False, False]))
    # bias-corrected EMA: after one step it is that step's value
    assert float(m.log["/bound/over_share"]) == pytest.approx(0.5)
    assert float(m.log["/bound/torque_overshoot"]) == pytest.approx(1.25)
    assert float(m.log["/jump/apex_gain"]) == 0.0  # no env finished an episode yet


def test_average_over_steps_and_apex_of_finished_episodes():
    m = TrainMetrics(2, "cpu")
    inside = _act([[0.0]] * 2, [[-1.0]] * 2, [[1.0]] * 2, [[0.0]] * 2, [[-1.0]] * 2, [[1.0]] * 2)
    outside = _act([[2.0]] * 2, [[-1.0]] * 2, [[1.0]] * 2, [[3.0]] * 2, [[-1.0]] * 2, [[1.0]] * 2)
    no = torch.tensor([False, False])
    m.update(outside, torch.tensor([0.2, 0.05]), no)            # share 1, overshoot 2
    m.update(inside, torch.tensor([0.25, 0.1]), torch.tensor([True, False]))  # env 0 ends: its apex 0.25
    k = 1.0 - EMA_RATE
    w = EMA_RATE * k + EMA_RATE
    assert float(m.log["/bound/over_share"]) == pytest.approx(EMA_RATE * k / w, rel=1e-5)
    assert float(m.log["/bound/torque_overshoot"]) == pytest.approx(2.0 * EMA_RATE * k / w, rel=1e-5)
    assert float(m.log["/jump/apex_gain"]) == pytest.approx(0.25)
    m.update(inside, torch.tensor([0.01, 0.4]), torch.tensor([False, True]))  # env 1 ends: apex 0.4; env 0 anew
    assert float(m.log["/jump/apex_gain"]) == pytest.approx((0.25 + 0.4) / 2)
    m.update(inside, torch.tensor([0.02, 0.0]), torch.tensor([True, False]))  # env 0's new episode peaked at 0.02
    assert float(m.log["/jump/apex_gain"]) == pytest.approx((0.02 + 0.4) / 2)
    m.clear()
    assert all(float(v) == 0.0 for v in m.log.values())


def test_env_logs_the_metrics_and_clears_them_after_warm_up():
    from legged_tendon.envs.registry import make_env

    env, _ = make_env("biped_jump", {"env.num_envs": 3, "domain_rand.push_robots": False}, device="cpu")
    log = env.extras["log"]
    assert set(TrainMetrics.TAGS) <= set(log)
    assert all(float(log[t]) == 0.0 for t in TrainMetrics.TAGS)  # nothing stepped yet
    for _ in range(3):
        env.step(torch.ones(3, env.num_actions))  # full actions: commands reach the bound
    assert 0.0 <= float(log["/bound/over_share"]) <= 1.0
    assert float(log["/bound/torque_overshoot"]) >= 0.0
    assert log["/bound/over_share"] is env.extras["log"]["/bound/over_share"]  # the same tensor: rsl_rl keeps refs
