"""BipedJump: a phase clock sets when the feet should be on the ground and how high the base should be.

Phase phi in [0, 1) advances with period ``jump.period``; phi < stance_fraction is stance (crouch,
push off), the rest is flight. The height target dips by ``crouch_depth`` in stance and rises by
``apex_gain`` over the standing height in flight.
"""

from __future__ import annotations

import math

import torch

from legged_tendon.envs.base.legged_robot import LeggedRobot


class BipedJump(LeggedRobot):
    # ---------------------------------------------------------------- phase and targets
    @property
    def phase(self) -> torch.Tensor:
        """Jump phase in [0, 1) per env."""
        t = self.episode_length_buf.float() * self.dt
        return torch.remainder(t / float(self.cfg.jump.period), 1.0)

    @property
    def stance_mask(self) -> torch.Tensor:
        """True where the phase asks for ground contact."""
        return self.phase < float(self.cfg.jump.stance_fraction)

    @property
    def height_target(self) -> torch.Tensor:
        """Base-height target of the phase, m."""
        j = self.cfg.jump
        s = float(j.stance_fraction)
        phi = self.phase
        stand = self.base_init_height
        crouch = stand - j.crouch_depth * torch.sin(math.pi * torch.clamp(phi / s, 0.0, 1.0))
        flight = stand + j.apex_gain * torch.sin(math.pi * torch.clamp((phi - s) / (1.0 - s), 0.0, 1.0))
        return torch.where(phi < s, crouch, flight)

    # ---------------------------------------------------------------- observations
    def _obs_phase(self) -> torch.Tensor:
        """sin and cos of 2*pi*phase (2)."""
        a = 2.0 * math.pi * self.phase
        return torch.stack([torch.sin(a), torch.cos(a)], dim=1)

    def _obs_height_target(self) -> torch.Tensor:
        """Privileged: base-height target minus current height, m (1)."""
        return (self.height_target - self.base_pos[:, 2])[:, None]

    # ---------------------------------------------------------------- rewards
    def _reward_base_height(self) -> torch.Tensor:
        """Squared distance to the phase's height target, m^2 (the paper's base_height term)."""
        return (self.base_pos[:, 2] - self.height_target) ** 2

    def _reward_height_tracking(self) -> torch.Tensor:
        """exp(-(h - h_target)^2 / sigma^2)."""
        sig = float(self.cfg.jump.height_sigma)
        return torch.exp(-((self.base_pos[:, 2] - self.height_target) ** 2) / sig**2)

    def _reward_jump_height(self) -> torch.Tensor:
        """Base height above standing during the flight phase, m (capped at jump.apex_gain)."""
        gain = (self.base_pos[:, 2] - self.base_init_height).clamp(0.0, float(self.cfg.jump.apex_gain))
        return gain * (~self.stance_mask).float()

    def _reward_feet_stance(self) -> torch.Tensor:
        """Feet off the ground while the phase is stance (count)."""
        return (~self.foot_contact).float().sum(1) * self.stance_mask.float()

    def _reward_feet_swing(self) -> torch.Tensor:
        """Feet on the ground while the phase is flight (count)."""
        return self.foot_contact.float().sum(1) * (~self.stance_mask).float()

    def _reward_feet_symmetry(self) -> torch.Tensor:
        """Left/right foot contact mismatch plus squared foot height difference (m^2 * 100)."""
        mismatch = (self.foot_contact[:, 0] != self.foot_contact[:, 1]).float()
        dz = self.foot_pos[:, 0, 2] - self.foot_pos[:, 1, 2]
        return mismatch + 100.0 * dz**2

    def _reward_hip_deviation(self) -> torch.Tensor:
        """|hip roll| + |hip yaw| deviation from the default pose, rad."""
        idx = self.idx["hip_roll_yaw"]
        return (self.dof_pos.index_select(1, idx) - self.default_dof_pos.index_select(0, idx)).abs().sum(1)

    def _reward_landing_impact(self) -> torch.Tensor:
        """Foot normal force above jump.impact_force, N (summed over feet)."""
        return (self.foot_force - float(self.cfg.jump.impact_force)).clamp(min=0.0).sum(1)
