"""The paper's metrics during training, for tensorboard (device tensors, updated in place every control step).

Tags (in the env's ``extras["log"]``; the Runner hands them to rsl-rl-lib's logger, which writes the value
at the end of each iteration):

* ``/bound/over_share``: share of joint-torque samples (envs x joints, the last physics substep of each
  control step) outside the dynamic safe interval [tau_j_safe_lo, tau_j_safe] (1e-6 N*m tolerance, as
  ``rl.metrics``), as an exponential moving average over about 1 / ``EMA_RATE`` = 100 control steps
  (bias-corrected, so the first steps are not pulled towards 0).
* ``/bound/torque_overshoot``: the same average of the mean distance of the commanded motor torque outside
  its clip interval [tau_m_bound_lo, tau_m_bound], N*m.
* ``/jump/apex_gain``: the highest base position above the start height in each env's last completed
  episode, m, averaged over the envs that completed one (0 before any did).

Bookkeeping only: no reward reads these, and ``update`` must run before the done envs are reset.
"""

from __future__ import annotations

from typing import Any

import torch

EMA_RATE = 0.01
TOL = 1e-6  # N*m, as rl.metrics.jump_metrics


class TrainMetrics:
    """Device buffers of the training metrics of one env and their in-place update."""

    TAGS = ("/bound/over_share", "/bound/torque_overshoot", "/jump/apex_gain")

    def __init__(self, num_envs: int, device: Any):
        z = lambda *s: torch.zeros(*s, device=device)
        self._ema_over, self._ema_shoot, self._ema_weight = z(()), z(()), z(())
        self._apex_cur, self._apex_last = z(num_envs), z(num_envs)
        self._finished = torch.zeros(num_envs, dtype=torch.bool, device=device)
        self.log = {tag: z(()) for tag in self.TAGS}  # the logged values (the same tensors every step)

    def update(self, act: dict[str, torch.Tensor], base_height_gain: torch.Tensor, done: torch.Tensor) -> None:
        """One control step. ``act``: the chain's buffers (N, D) N*m; ``base_height_gain`` (N,) m above the start
        height; ``done`` (N,) bool, the envs whose episode ends with this step (before their reset)."""
        tau_j = act["tau_j"]
        over = ((tau_j > act["tau_j_safe"] + TOL) | (tau_j < act["tau_j_safe_lo"] - TOL)).float().mean()
        cmd = act["tau_cmd"]
        shoot = torch.clamp(torch.maximum(cmd - act["tau_m_bound"], act["tau_m_bound_lo"] - cmd), min=0.0).mean()
        keep = 1.0 - EMA_RATE
        self._ema_over.mul_(keep).add_(EMA_RATE * over)
        self._ema_shoot.mul_(keep).add_(EMA_RATE * shoot)
        self._ema_weight.mul_(keep).add_(EMA_RATE)
        self.log["/bound/over_share"].copy_(self._ema_over / self._ema_weight)
        self.log["/bound/torque_overshoot"].copy_(self._ema_shoot / self._ema_weight)
        torch.maximum(self._apex_cur, torch.nan_to_num(base_height_gain, nan=0.0), out=self._apex_cur)
        self._apex_last.copy_(torch.where(done, self._apex_cur, self._apex_last))
        self._finished |= done
        self._apex_cur.masked_fill_(done, 0.0)
        count = self._finished.sum().clamp(min=1)
        self.log["/jump/apex_gain"].copy_(torch.where(self._finished, self._apex_last, 0.0).sum() / count)

    def clear(self) -> None:
        """Back to the state after construction (the env's warm-up runs are undone with this)."""
        for t in (self._ema_over, self._ema_shoot, self._ema_weight, self._apex_cur, self._apex_last, *self.log.values()):
            t.zero_()
        self._finished.zero_()
