"""Domain randomisation as an object the env holds, with start-up, reset and step hooks.

* start-up (host, once): per-world ground friction and added torso mass in the Newton model;
* reset (device, masked, from the env's random pool): motor strength, lambda (tendon joints), tendon
  stiffness K (the chain derives the encoders' compliance from it), the bound's epsilon and the action
  delay (control steps) of the envs that reset;
* step (device): every ``push_interval_s`` a random horizontal velocity on every base.

All randomness comes from the env's ``RandomPool`` (refreshed once per step outside any graph), all
writes are masked and in place, so the reset and step hooks are graph-capturable and sync-free.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import warp as wp

from legged_tendon.envs.base.config import Cfg, ConfigError
from legged_tendon.envs.base.random_pool import RandomPool


def _range(cfg: Cfg, name: str, lo_min: float | None = None) -> tuple[float, float]:
    r = getattr(cfg, name)
    try:
        lo, hi = (float(x) for x in r)
    except (TypeError, ValueError):
        raise ConfigError(f"domain_rand.{name}: expected (low, high), got {r!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi) or (lo_min is not None and lo <= lo_min):
        bound = f" with low > {lo_min}" if lo_min is not None else ""
        raise ConfigError(f"domain_rand.{name}: expected finite (low <= high){bound}, got {r!r}")
    return lo, hi


class DomainRandomization:
    """The env's randomisation; owns its state (per-env friction and added mass, the nominal lambda).

    Args:
        cfg: the ``domain_rand`` config section.
        env: the environment (its worlds, chain, random pool, state views).
    """

    POOL = (("dr_strength", "D"), ("dr_lam", "D"), ("dr_K", 1), ("dr_eps", 1), ("dr_delay", 1), ("push", 2))

    def __init__(self, cfg: Cfg, env: Any):
        self.cfg, self.env = cfg, env
        self.friction_range = _range(cfg, "friction_range", 0.0)
        self.added_mass_range = _range(cfg, "added_mass_range")
        self.strength_range = _range(cfg, "motor_strength_range", 0.0)
        self.stiffness_range = _range(cfg, "stiffness_scale_range", 0.0)
        self.epsilon_range = _range(cfg, "epsilon_range", 0.0)
        d = cfg.action_delay_range
        if (len(d) != 2 or not all(isinstance(x, int) and not isinstance(x, bool) for x in d) or d[0] < 0
                or d[0] > d[1]):
            raise ConfigError(f"domain_rand.action_delay_range: expected integer control steps (low <= high, >= 0), "
                              f"got {d!r}")
        self.delay_range = (int(d[0]), int(d[1]))
        interval = float(cfg.push_interval_s)
        if not interval > 0:
            raise ConfigError(f"domain_rand.push_interval_s: expected > 0 s, got {interval}")
        self.push_interval = max(int(round(interval / env.control_dt)), 1)
        n, dev = env.num_envs, env.device
        self.friction = torch.ones(n, device=dev)
        self.added_mass = torch.zeros(n, device=dev)

    @property
    def max_action_delay(self) -> int:
        """Longest action delay, control steps (sizes the chain's action history)."""
        return self.delay_range[1]

    def reserve(self, pool: RandomPool, num_dof: int) -> None:
        for name, width in self.POOL:
            pool.reserve(name, num_dof if width == "D" else width)

    # ------------------------------------------------------------------ hooks
    def on_startup(self) -> None:
        """Per-world ground friction and torso mass in the Newton model (host, once)."""
        import newton

        cfg, env = self.cfg, self.env
        w, n, rng = env.worlds, env.num_envs, env.rng
        model = w.model
        flags = 0
        if cfg.randomize_friction:
            mu = model.shape_material_mu.numpy()
            shape_world = model.shape_world.numpy()
            per_env = rng.uniform(*self.friction_range, n)
            robot = shape_world >= 0
            mu[robot] = per_env[shape_world[robot]]
            model.shape_material_mu.assign(mu)
            self.friction.copy_(torch.tensor(per_env, dtype=torch.float32))
            flags |= newton.ModelFlags.SHAPE_PROPERTIES
        if cfg.randomize_base_mass:
            nb = len(w.body_names)
            mass, inv = model.body_mass.numpy(), model.body_inv_mass.numpy()
            added = rng.uniform(*self.added_mass_range, n)
            base_ids = np.arange(n) * nb
            scale = (mass[base_ids] + added) / mass[base_ids]
            if np.any(scale <= 0):
                raise ConfigError(f"domain_rand.added_mass_range {self.added_mass_range}: the torso mass would be <= 0")
            mass[base_ids] *= scale
            inv[base_ids] /= scale
            inertia = model.body_inertia.numpy()
            inertia[base_ids] *= scale[:, None, None]
            model.body_mass.assign(mass)
            model.body_inv_mass.assign(inv)
            model.body_inertia.assign(inertia)
            model.body_inv_inertia.assign(np.linalg.inv(inertia.astype(np.float64)).astype(np.float32))
            self.added_mass.copy_(torch.tensor(added, dtype=torch.float32))
            flags |= newton.ModelFlags.BODY_INERTIAL_PROPERTIES
        if flags and env.cfg.sim.solver == "mujoco":
            w.solver.notify_model_changed(flags)
        ch, spec = env.chain, env.setup.spec
        dev = env.device
        self._strength = wp.to_torch(ch.strength)
        self._lam = wp.to_torch(ch.lam)
        self._K = wp.to_torch(ch.K)
        self._eps = wp.to_torch(ch.eps)
        self._delay = wp.to_torch(ch.action_delay)
        self._lam_nominal = torch.tensor(spec.lam, dtype=torch.float32, device=dev)
        self._tendon = torch.tensor(spec.tendon, device=dev)
        self._lam_range = tuple(float(x) for x in spec.params.lambda_range)

    def _uniform(self, name: str, lo: float, hi: float) -> torch.Tensor:
        return lo + (hi - lo) * self.env.pool.u(name)

    def on_reset(self, mask: torch.Tensor) -> None:
        """New actuator parameters and action delays for the envs in ``mask`` (bool, N); device-only."""
        cfg, env = self.cfg, self.env
        m = mask[:, None]
        if cfg.randomize_motor_strength:
            self._strength.copy_(torch.where(m, self._uniform("dr_strength", *self.strength_range), self._strength))
        if cfg.randomize_lambda and env.setup.spec.coupled_model:
            lam = torch.where(self._tendon, self._uniform("dr_lam", *self._lam_range), self._lam_nominal)
            self._lam.copy_(torch.where(m, lam, self._lam))
        if cfg.randomize_stiffness:
            K = env.setup.spec.K * self._uniform("dr_K", *self.stiffness_range)[:, 0]
            self._K.copy_(torch.where(mask, K, self._K))
        if cfg.randomize_epsilon:
            self._eps.copy_(torch.where(mask, self._uniform("dr_eps", *self.epsilon_range)[:, 0], self._eps))
        lo, hi = self.delay_range
        delay = (lo + torch.floor(env.pool.u("dr_delay")[:, 0] * (hi - lo + 1))).to(torch.int32).clamp(lo, hi)
        self._delay.copy_(torch.where(mask, delay, self._delay))

    def on_step(self, step: int) -> None:
        """Every ``push_interval`` control steps, a random horizontal base velocity (m/s) on every env."""
        if not self.cfg.push_robots or step == 0 or step % self.push_interval != 0:
            return
        v = float(self.cfg.max_push_vel_xy)
        self.env.joint_qd[:, :2] += self._uniform("push", -v, v)
