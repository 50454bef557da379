"""The rollout plot: the whole rollout (not only its first seconds), resets marked, the bound's two ends."""

from __future__ import annotations

import numpy as np

from legged_tendon.rl.figures import _series, rollouts_figure
from legged_tendon.rl.rollout import Rollout


def _rollout(T=400, N=2, D=10, dt=0.02):
    rng = np.random.default_rng(0)
    quat = np.zeros((T, N, 4))
    quat[..., 0] = 1.0
    ch = {"q": rng.normal(size=(T, N, D)), "qd": rng.normal(size=(T, N, D)), "tau_j": rng.normal(size=(T, N, D)),
          "tau_j_safe": np.full((T, N, D), 50.0), "base_quat": quat, "base_pos": np.zeros((T, N, 3)),
          "x_foot_z": np.zeros((T, N, 2))}
    done = np.zeros((T, N), dtype=bool)
    done[149, 0] = done[299, 0] = True
    return Rollout(ch, done, done.copy(), None, dt, 0.8)


def test_full_rollout_and_reset_times():
    ro = _rollout()
    s = _series(ro, seconds=None)
    assert len(s["t"]) == 400 and s["t"][-1] == 399 * 0.02     # 8 s, not the first 4 s
    np.testing.assert_allclose(s["resets"], [3.0, 6.0])        # the step after each done flag
    np.testing.assert_array_equal(s["safe_lo"], -s["safe"])     # a log without the lower end: symmetric
    assert len(_series(ro)["t"]) == 200                         # the comparison figures keep their 4 s window


def test_lower_bound_channel_is_plotted_when_present(tmp_path):
    ro = _rollout()
    ro.channels["tau_j_safe_lo"] = np.full_like(ro.channels["tau_j_safe"], -20.0)
    s = _series(ro, seconds=None)
    assert (s["safe_lo"] == -20.0).all()
    p = rollouts_figure([(ro, "x")], tmp_path / "r.png", "t", seconds=None)
    assert p.stat().st_size > 10_000
