"""Observation terms: ``_obs_<name>(self) -> Tensor (N, k)`` in SI units, and how a group is assembled.

A term is declared once, by its method; everything else about it is keyed by the same name in the
config: the groups list names (``observations.policy`` / ``critic``), ``observations.scales.<name>``
multiplies it (default 1), ``observations.noise.<name>`` is the half width of uniform noise added to the
policy group (SI units of the term, times ``noise_level``). Every group is then NaN-scrubbed and clipped
to ``observations.clip``. Unknown names in any of these fail at construction. Terms read the env's state
buffers only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from legged_tendon.envs.base.config import Cfg, ConfigError


@dataclass(frozen=True)
class ObsLayout:
    """Resolved observation groups: per group the term names, their scale and noise half width, widths."""

    groups: dict[str, tuple[str, ...]]
    scale: dict[str, float]
    noise: dict[str, float]
    width: dict[str, int]
    clip: float
    add_noise: bool
    noise_level: float

    def slices(self, group: str) -> dict[str, slice]:
        """Column slice of each term in a group's buffer."""
        out, i = {}, 0
        for name in self.groups[group]:
            out[name] = slice(i, i + self.width[name])
            i += self.width[name]
        return out

    def group_width(self, group: str) -> int:
        return sum(self.width[n] for n in self.groups[group])


def _finite_float(v: object, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not float(v) == float(v) or abs(float(v)) == float("inf"):
        raise ConfigError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def check_obs_names(env_class: type, cfg: Cfg) -> None:
    """ConfigError for an observation term name (groups, scales, noise) the env class does not provide."""
    known = sorted(n[5:] for n in dir(env_class) if n.startswith("_obs_"))
    for section in ("policy", "critic", "scales", "noise"):
        for name in getattr(cfg, section):
            if f"_obs_{name}" not in dir(env_class):
                raise ConfigError(f"observations.{section}: unknown term {name!r} (known: {', '.join(known)})")


def obs_layout(env: object, cfg: Cfg) -> ObsLayout:
    """Check the observation config against the env's terms and resolve it (needs the env's buffers to
    measure each term's width)."""
    known = sorted(n[5:] for n in dir(type(env)) if n.startswith("_obs_"))
    groups = {}
    for group in ("policy", "critic"):
        names = tuple(getattr(cfg, group))
        for name in names:
            if f"_obs_{name}" not in dir(type(env)):
                raise ConfigError(f"observations.{group}: unknown term {name!r} (known: {', '.join(known)})")
        groups[group] = names
    for section in ("scales", "noise"):
        for name in getattr(cfg, section):
            if f"_obs_{name}" not in dir(type(env)):
                raise ConfigError(f"observations.{section}: unknown term {name!r} (known: {', '.join(known)})")
    scale = {n: _finite_float(cfg.scales.get(n, 1.0), f"observations.scales.{n}") for n in known}
    noise = {n: _finite_float(cfg.noise.get(n, 0.0), f"observations.noise.{n}") for n in known}
    if any(v < 0 for v in noise.values()):
        raise ConfigError(f"observations.noise: half widths must be >= 0, got {dict(cfg.noise.items())}")
    clip = _finite_float(cfg.clip, "observations.clip")
    if not clip > 0:
        raise ConfigError(f"observations.clip: expected > 0, got {clip}")
    used = sorted({n for g in groups.values() for n in g})
    width = {n: int(getattr(env, f"_obs_{n}")().shape[1]) for n in used}
    return ObsLayout(groups, scale, noise, width, clip, bool(cfg.add_noise),
                     _finite_float(cfg.noise_level, "observations.noise_level"))


class BaseObservations:
    def _obs_base_lin_vel(self) -> torch.Tensor:
        """Base linear velocity in the base frame, m/s (3)."""
        return self.base_lin_vel

    def _obs_base_ang_vel(self) -> torch.Tensor:
        """Base angular velocity in the base frame, rad/s (3)."""
        return self.base_ang_vel

    def _obs_projected_gravity(self) -> torch.Tensor:
        """Gravity direction in the base frame, unit vector (3)."""
        return self.projected_gravity

    def _obs_dof_pos(self) -> torch.Tensor:
        """Joint positions minus the default pose, rad (D)."""
        return self.dof_pos - self.default_dof_pos

    def _obs_dof_vel(self) -> torch.Tensor:
        """Joint velocities, rad/s (D)."""
        return self.dof_vel

    def _obs_actions(self) -> torch.Tensor:
        """Previous policy actions, after clipping and the non-finite guard (D)."""
        return self.actions

    def _obs_base_height(self) -> torch.Tensor:
        """Base height above the ground, m (1)."""
        return self.base_pos[:, 2:3]

    def _obs_foot_contact(self) -> torch.Tensor:
        """Foot contact flags, 0/1 (feet)."""
        return self.foot_contact.float()

    def _obs_foot_force(self) -> torch.Tensor:
        """Foot normal forces, N (feet)."""
        return self.foot_force

    def _obs_torque_headroom(self) -> torch.Tensor:
        """Where the applied joint torque sits in the dynamic safe interval [lo, hi] (D): (tau_j - centre) /
        (half-width + 1 N*m), so about -1 / +1 at the ends and |.| > 1 over the bound; for a symmetric bound
        (lo = -hi) this is tau_j / (tau_j_safe + 1)."""
        hi, lo = self.act["tau_j_safe"], self.act["tau_j_safe_lo"]
        return (self.act["tau_j"] - 0.5 * (hi + lo)) / (0.5 * (hi - lo) + 1.0)

    def _obs_actuator_params(self) -> torch.Tensor:
        """Privileged: randomised lambda (tendon joints, x10) and tendon stiffness relative to nominal - 1 (3)."""
        lam = self.chain_lam.index_select(1, self.idx["tendon"])
        return torch.cat([lam * 10.0, (self.chain_K / self.setup.spec.K)[:, None] - 1.0], dim=1)
