"""Observation terms: ``_obs_<name>(self) -> Tensor (N, k)``, already scaled by obs_scales.

The config lists the terms of each group by name (``observations.policy``); noise is added per term
from ``noise.noise_scales`` (in the term's unscaled units). Terms read the env's state buffers only.
"""

from __future__ import annotations

import torch

_SCALE_OF = {"base_lin_vel": "lin_vel", "base_ang_vel": "ang_vel", "dof_pos": "dof_pos", "dof_vel": "dof_vel",
             "base_height": "height", "foot_force": "force"}


class BaseObservations:
    def _obs_scale(self, name: str) -> float:
        key = _SCALE_OF.get(name)
        return float(getattr(self.cfg.normalization.obs_scales, key)) if key else 1.0

    def _obs_base_lin_vel(self) -> torch.Tensor:
        """Base linear velocity in the base frame, m/s (3)."""
        return self.base_lin_vel * self._obs_scale("base_lin_vel")

    def _obs_base_ang_vel(self) -> torch.Tensor:
        """Base angular velocity in the base frame, rad/s (3)."""
        return self.base_ang_vel * self._obs_scale("base_ang_vel")

    def _obs_projected_gravity(self) -> torch.Tensor:
        """Gravity direction in the base frame (3)."""
        return self.projected_gravity

    def _obs_dof_pos(self) -> torch.Tensor:
        """Joint positions minus the default pose, rad (D)."""
        return (self.dof_pos - self.default_dof_pos) * self._obs_scale("dof_pos")

    def _obs_dof_vel(self) -> torch.Tensor:
        """Joint velocities, rad/s (D)."""
        return self.dof_vel * self._obs_scale("dof_vel")

    def _obs_actions(self) -> torch.Tensor:
        """Previous policy actions (D)."""
        return self.actions

    def _obs_base_height(self) -> torch.Tensor:
        """Base height above the ground, m (1)."""
        return self.base_pos[:, 2:3] * self._obs_scale("base_height")

    def _obs_foot_contact(self) -> torch.Tensor:
        """Foot contact flags (feet)."""
        return self.foot_contact.float()

    def _obs_foot_force(self) -> torch.Tensor:
        """Foot normal forces, N (feet)."""
        return self.foot_force * self._obs_scale("foot_force")

    def _obs_torque_headroom(self) -> torch.Tensor:
        """Applied joint torque over the dynamic safe bound (D); > 1 means over the bound."""
        return self.act["tau_j"] / (self.act["tau_j_safe"] + 1.0)

    def _obs_actuator_params(self) -> torch.Tensor:
        """Privileged: randomised lambda (tendon joints) and tendon stiffness scale (3)."""
        lam = self.chain_lam.index_select(1, self.idx["tendon"])
        return torch.cat([lam * 10.0, (self.chain_K / self.actuator_params.K)[:, None] - 1.0], dim=1)
