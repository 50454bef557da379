"""Domain randomisation: start-up (friction, added base mass) and per reset on the device
(motor strength, lambda, tendon stiffness K, epsilon, action delay); pushes at a fixed interval.

All per-reset sampling uses the env's torch generator and masked writes (no host sync).
"""

from __future__ import annotations

import numpy as np
import torch
import warp as wp


def apply_startup(env) -> None:
    """Randomise per-world friction and torso mass (Newton model), and set up the chain's
    per-env parameter views. Host-side; runs once at construction."""
    dr = env.cfg.domain_rand
    w = env.worlds
    model = w.model
    n = env.num_envs
    import newton

    flags = 0
    if dr.randomize_friction:
        mu = model.shape_material_mu.numpy()
        shape_world = model.shape_world.numpy()
        lo, hi = dr.friction_range
        per_env = env.rng.uniform(lo, hi, n)
        robot = shape_world >= 0
        mu[robot] = per_env[shape_world[robot]]
        model.shape_material_mu.assign(mu)
        env.friction = torch.tensor(per_env, dtype=torch.float32, device=env.device)
        flags |= newton.ModelFlags.SHAPE_PROPERTIES
    else:
        env.friction = torch.ones(n, device=env.device)
    nb = len(w.body_names)
    if dr.randomize_base_mass:
        mass = model.body_mass.numpy()
        inv = model.body_inv_mass.numpy()
        lo, hi = dr.added_mass_range
        added = env.rng.uniform(lo, hi, n)
        base_ids = np.arange(n) * nb
        scale = (mass[base_ids] + added) / mass[base_ids]
        mass[base_ids] *= scale
        inv[base_ids] /= scale
        inertia = model.body_inertia.numpy()
        inertia[base_ids] *= scale[:, None, None]
        model.body_mass.assign(mass)
        model.body_inv_mass.assign(inv)
        model.body_inertia.assign(inertia)
        model.body_inv_inertia.assign(np.linalg.inv(inertia.astype(np.float64)).astype(np.float32))
        env.added_mass = torch.tensor(added, dtype=torch.float32, device=env.device)
        flags |= newton.ModelFlags.BODY_INERTIAL_PROPERTIES
    else:
        env.added_mass = torch.zeros(n, device=env.device)
    if flags and env.cfg.sim.solver == "mujoco":
        w.solver.notify_model_changed(flags)
    ch = env.chain
    env.chain_lam = wp.to_torch(ch.lam)
    env.chain_K = wp.to_torch(ch.K)
    env.chain_eps = wp.to_torch(ch.eps)
    env.chain_strength = wp.to_torch(ch.strength)
    env.chain_compliance = wp.to_torch(ch.compliance)
    p = env.actuator_params
    dev = env.device
    env._lam_nominal = env.chain_lam[0].clone()
    env._tendon_mask = torch.tensor(np.tile(p.tendon_stage > 0, 2), device=dev)
    env._r2 = torch.tensor(np.tile(p.r_m**2, 2), dtype=torch.float32, device=dev)
    elastic = env.cfg.actuator.elastic
    env._elastic_on = elastic != "none" and env.cfg.actuator.model == "coupled"
    env._residual = 1.0 if elastic == "residual" else 0.0


def _uniform(env, name: str, lo: float, hi: float) -> torch.Tensor:
    """Uniform [lo, hi) numbers from the env's random pool slice ``name``."""
    return lo + (hi - lo) * env.pool.u(name)


def resample_on_reset(env, mask: torch.Tensor) -> None:
    """Draw new actuator parameters for the envs in ``mask`` (bool, N); device-only."""
    dr = env.cfg.domain_rand
    m = mask[:, None]
    if dr.randomize_motor_strength:
        s = _uniform(env, "dr_strength", *dr.motor_strength_range)
        env.chain_strength.copy_(torch.where(m, s, env.chain_strength))
    if dr.randomize_lambda and env.cfg.actuator.model == "coupled":
        lo, hi = env.actuator_params.lambda_range
        lam = torch.where(env._tendon_mask, _uniform(env, "dr_lam", lo, hi), env._lam_nominal)
        env.chain_lam.copy_(torch.where(m, lam, env.chain_lam))
    pl = env.cfg.plant
    k_scale = float(pl.stiffness_scale) if pl.enabled else 1.0
    if dr.randomize_stiffness or k_scale != 1.0:
        lo, hi = dr.stiffness_scale_range if dr.randomize_stiffness else (1.0, 1.0)
        K = env.actuator_params.K * k_scale * _uniform(env, "dr_K", lo, hi)[:, 0]
        env.chain_K.copy_(torch.where(mask, K, env.chain_K))
        if env._elastic_on:
            r2 = env._r2.clamp(min=1e-12)
            comp = 1.0 / (env.chain_K[:, None] * r2) - env._residual / (env.actuator_params.K * r2)
            env.chain_compliance.copy_(torch.where(m & env._tendon_mask, comp, env.chain_compliance))
    if dr.randomize_epsilon:
        env.chain_eps.copy_(torch.where(mask, _uniform(env, "dr_eps", *dr.epsilon_range)[:, 0], env.chain_eps))
    extra = int(pl.extra_delay_steps) if pl.enabled else 0
    lo, hi = int(dr.action_delay_range[0]) + extra, int(dr.action_delay_range[1]) + extra
    delay = (lo + torch.floor(env.pool.u("dr_delay")[:, 0] * (hi - lo + 1))).long().clamp(lo, hi)
    env.action_delay.copy_(torch.where(mask, delay, env.action_delay))


def push(env) -> None:
    """Every push_interval_s, add a random horizontal velocity to every base (m/s)."""
    dr = env.cfg.domain_rand
    if not dr.push_robots:
        return
    interval = max(int(round(dr.push_interval_s / env.dt)), 1)
    if env.common_step_counter == 0 or env.common_step_counter % interval != 0:
        return
    v = dr.max_push_vel_xy
    env.joint_qd[:, :2] += _uniform(env, "push", -v, v)
