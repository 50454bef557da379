"""Reward terms: ``_reward_<name>(self) -> Tensor (N,)``, unscaled; the env multiplies by
``rewards.scales.<name> * dt``. Terms are pure functions of the env's buffers (no side effects)."""

from __future__ import annotations

import torch


class BaseRewards:
    def _reward_termination(self) -> torch.Tensor:
        """1 when the episode ends by falling or a bad state (not by the time limit)."""
        return (self.terminated_buf & ~self.time_out_buf).float()

    def _reward_alive(self) -> torch.Tensor:
        """1 every step."""
        return torch.ones(self.num_envs, device=self.device)

    def _reward_torques(self) -> torch.Tensor:
        """Sum of squared applied joint torques, (N*m)^2."""
        return (self.act["tau_j"] ** 2).sum(1)

    def _reward_dof_pos_limits(self) -> torch.Tensor:
        """Joint positions beyond the soft limits, rad (summed)."""
        lo = (self.soft_dof_pos_limits[:, 0] - self.dof_pos).clamp(min=0.0)
        hi = (self.dof_pos - self.soft_dof_pos_limits[:, 1]).clamp(min=0.0)
        return (lo + hi).sum(1)

    def _reward_torque_limits(self) -> torch.Tensor:
        """Soft-limit penalty: sum_i of the distance of tau_cmd,i outside centre_i +- 0.95 half-width_i of the motor
        bound interval [tau_m_bound_lo, tau_m_bound], N*m (paper eq. 31: max(|tau_cmd| - 0.95 tau_m,safe, 0) for a
        symmetric bound); computed by the actuator chain."""
        return self.act_penalty.sum(1)

    def _reward_action_rate(self) -> torch.Tensor:
        """Squared change of the actions."""
        return ((self.actions - self.last_actions) ** 2).sum(1)

    def _reward_dof_vel(self) -> torch.Tensor:
        """Squared joint velocities, (rad/s)^2."""
        return (self.dof_vel**2).sum(1)

    def _reward_dof_acc(self) -> torch.Tensor:
        """Squared joint accelerations, (rad/s^2)^2."""
        return (((self.dof_vel - self.last_dof_vel) / self.dt) ** 2).sum(1)

    def _reward_orientation(self) -> torch.Tensor:
        """Squared horizontal components of the projected gravity (tilt)."""
        return (self.projected_gravity[:, :2] ** 2).sum(1)

    def _reward_ang_vel_xy(self) -> torch.Tensor:
        """Squared roll/pitch rates, (rad/s)^2."""
        return (self.base_ang_vel[:, :2] ** 2).sum(1)

    def _reward_lin_vel_xy(self) -> torch.Tensor:
        """Squared horizontal base velocity (world), (m/s)^2."""
        return (self.base_lin_vel_w[:, :2] ** 2).sum(1)

    def _reward_base_height(self) -> torch.Tensor:
        """Squared distance of the base height to rewards.base_height_target, m^2."""
        return (self.base_pos[:, 2] - self.cfg.rewards.base_height_target) ** 2
