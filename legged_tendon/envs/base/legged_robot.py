"""LeggedRobot: rsl-rl-lib 5.x VecEnv of N Newton worlds with the tendon actuator chain in the loop.

step(actions):  clip -> action delay (per env) -> [graph: substeps x (actuator chain -> Newton step)
-> foot forces] -> state buffers -> pushes -> terminations -> rewards -> resets of done envs ->
observations. Everything stays on the device; nothing in step() reads back to the host.

Observation terms are ``_obs_<name>`` methods (see ``observations.py``) and reward terms
``_reward_<name>`` methods (``rewards.py``); the config lists term names and scales, and unknown
names fail at construction.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
import warp as wp
from tensordict import TensorDict

from legged_tendon import ROBOTS_DIR
from legged_tendon.assets.actuator_params import load_actuator_params
from legged_tendon.assets.mjcf_writer import standing_height
from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES, load_robot_params
from legged_tendon.envs.base import domain_rand
from legged_tendon.envs.base.config import Cfg, ConfigError
from legged_tendon.envs.base.math_utils import quat_rotate_inverse, quat_to_roll_pitch
from legged_tendon.envs.base.observations import BaseObservations
from legged_tendon.envs.base.rewards import BaseRewards
from legged_tendon.kernels.chain import ActuatorChain, ChainConfig
from legged_tendon.sim.device import share_stream_with_torch
from legged_tendon.sim.world import RobotWorlds, SimSettings

try:  # rsl-rl-lib's abstract VecEnv (attributes documented there)
    from rsl_rl.env import VecEnv
except ImportError:  # pragma: no cover
    VecEnv = object  # type: ignore[misc,assignment]


class LeggedRobot(BaseObservations, BaseRewards, VecEnv):
    """Vectorised legged-robot environment.

    Args:
        cfg: resolved environment config (``resolve(LeggedRobotCfg subclass)``).
        device: torch/warp device string ("cpu", "cuda:0").
        seed: seed of the environment's random streams.
    """

    def __init__(self, cfg: Cfg, device: str = "cpu", seed: int = 0):
        self.cfg = cfg
        self.device = device
        self.wp_device = wp.get_device(device)
        share_stream_with_torch(device)
        self.generator = torch.Generator(device=device)
        self.generator.manual_seed(int(seed))
        self.rng = np.random.default_rng(int(seed))
        self.num_envs = int(cfg.env.num_envs)
        self.dt = float(cfg.sim.dt) * int(cfg.control.decimation)
        self.max_episode_length = int(math.ceil(cfg.env.episode_length_s / self.dt))
        self._load_robot()
        self._check_terms()
        self._build_sim()
        self._build_chain()
        self._alloc_buffers()
        domain_rand.apply_startup(self)
        self._capture()
        self.reset()

    # ------------------------------------------------------------------ construction
    def _load_robot(self) -> None:
        folder = ROBOTS_DIR / self.cfg.asset.robot
        self.robot = load_robot_params(folder / "robot.toml")
        params = load_actuator_params(folder / "actuators.toml")
        if self.cfg.actuator.bound_mode is not None:
            params = params.replace(bound_mode=self.cfg.actuator.bound_mode)
        self.actuator_params = params
        self.mjcf_path = folder / f"{self.robot.name}.xml"
        self.joint_names = [f"{s}_{j}" for s in LEG_NAMES for j in JOINT_NAMES]
        self.num_actions = self.num_dof = len(self.joint_names)
        self.default_dof_pos_np = np.array([self.robot.default_angle(s, j) for s in LEG_NAMES for j in JOINT_NAMES])
        lim = np.array([self.robot.joint_range(s, j) for s in LEG_NAMES for j in JOINT_NAMES])
        self.dof_limits_np = lim
        h = self.cfg.init_state.base_height
        self.base_init_height = float(standing_height(self.robot) + 0.002 if h is None else h)

    def _check_terms(self) -> None:
        obs_cfg = self.cfg.observations
        for group in ("policy", "critic"):
            for name in getattr(obs_cfg, group):
                if not hasattr(self, f"_obs_{name}"):
                    raise ConfigError(f"observations.{group}: unknown term {name!r} (no method _obs_{name}; "
                                      f"known: {sorted(self.observation_terms())})")
        for name in self.cfg.noise.noise_scales:
            if not hasattr(self, f"_obs_{name}"):
                raise ConfigError(f"noise.noise_scales: unknown observation term {name!r}")
        self.reward_scales = {}
        for name, scale in self.cfg.rewards.scales.items():
            if not hasattr(self, f"_reward_{name}"):
                raise ConfigError(f"rewards.scales: no method _reward_{name} for reward {name!r} "
                                  f"(known: {sorted(self.reward_terms())})")
            if scale != 0.0:
                self.reward_scales[name] = float(scale) * self.dt

    @classmethod
    def observation_terms(cls) -> list[str]:
        """Names of all observation terms this environment class provides."""
        return [n[5:] for n in dir(cls) if n.startswith("_obs_")]

    @classmethod
    def reward_terms(cls) -> list[str]:
        """Names of all reward terms this environment class provides."""
        return [n[8:] for n in dir(cls) if n.startswith("_reward_")]

    def _build_sim(self) -> None:
        c = self.cfg
        settings = SimSettings(dt=self.dt, substeps=int(c.control.decimation), solver=c.sim.solver,
                               iterations=c.sim.iterations, ls_iterations=c.sim.ls_iterations,
                               njmax=c.sim.njmax, nconmax=c.sim.nconmax, cone=c.sim.cone)
        ground_mu = c.domain_rand.friction_range[0] if c.domain_rand.randomize_friction else None
        self.worlds = RobotWorlds(self.mjcf_path, self.num_envs, self.default_dof_pos_np, self.base_init_height,
                                  settings, self.wp_device, tuple(c.asset.foot_bodies), ground_friction=ground_mu)
        if self.worlds.joint_names != self.joint_names:
            raise ConfigError(f"asset: MJCF joint order {self.worlds.joint_names} differs from {self.joint_names}")
        w = self.worlds
        self.joint_q = wp.to_torch(w.joint_q)            # (N, 7 + D) views into the Newton state
        self.joint_qd = wp.to_torch(w.joint_qd)          # (N, 6 + D)
        self.dof_pos = self.joint_q[:, 7:]
        self.dof_vel = self.joint_qd[:, 6:]
        self.foot_force = wp.to_torch(w.foot_force)      # (N, feet) normal force, N
        nb = len(w.body_names)
        self.body_q = wp.to_torch(w.state.body_q).view(self.num_envs, nb, 7)
        self.foot_body_ids = [i for i, n in enumerate(w.body_names) if n.endswith("_foot")]
        self.default_joint_q = wp.to_torch(w.default_state_q).view(self.num_envs, -1).clone()

    def _build_chain(self) -> None:
        c = self.cfg
        def per_joint(d: Any) -> tuple[float, ...]:
            unknown = set(d) - set(JOINT_NAMES)
            if unknown:
                raise ConfigError(f"control.stiffness/damping: unknown joints {sorted(unknown)}")
            return tuple(float(d[j]) for j in JOINT_NAMES)
        scale = c.control.action_scale if c.control.control_type == "P" else c.control.torque_scale
        chain_cfg = ChainConfig(model=c.actuator.model, control_type=c.control.control_type,
                                clip_mode=c.actuator.clip_mode, elastic=c.actuator.elastic,
                                apply_motor_error=bool(c.actuator.apply_motor_error),
                                action_scale=(float(scale),) * 5, kp=per_joint(c.control.stiffness),
                                kd=per_joint(c.control.damping), default_q=tuple(self.default_dof_pos_np[:5]))
        self.chain = ActuatorChain(self.actuator_params, chain_cfg, self.num_envs, 2, self.wp_device)
        self.chain_actions_wp = wp.zeros((self.num_envs, self.num_dof), dtype=float, device=self.wp_device)
        self.applied_actions = wp.to_torch(self.chain_actions_wp)
        self.act = {name: wp.to_torch(buf) for name, buf in self.chain.buffers.items()}
        self.act_penalty = wp.to_torch(self.chain.penalty)

    def _alloc_buffers(self) -> None:
        n, d, dev = self.num_envs, self.num_dof, self.device
        z = lambda *s: torch.zeros(*s, device=dev)
        self.actions, self.last_actions = z(n, d), z(n, d)
        self.last_dof_vel = z(n, d)
        lo, hi = self.cfg.domain_rand.action_delay_range
        self.max_delay = int(hi)
        self.action_hist = z(n, self.max_delay + 1, d)
        self.action_delay = torch.zeros(n, dtype=torch.long, device=dev)
        self.env_ids = torch.arange(n, device=dev)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.reset_buf = torch.ones(n, dtype=torch.bool, device=dev)
        self.time_out_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.terminated_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.bad_state_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.rew_buf = z(n)
        self.episode_sums = {k: z(n) for k in self.reward_scales}
        self.last_episode_sums = {k: z(n) for k in self.reward_scales}
        self.world_mask = torch.zeros(n + 1, dtype=torch.bool, device=dev)
        self.world_mask_wp = wp.from_torch(self.world_mask, dtype=wp.bool)
        self.chain_mask = torch.zeros(n, dtype=torch.int32, device=dev)
        self.default_dof_pos = torch.tensor(self.default_dof_pos_np, dtype=torch.float32, device=dev)
        self.dof_pos_limits = torch.tensor(self.dof_limits_np, dtype=torch.float32, device=dev)
        mid = self.dof_pos_limits.mean(1)
        half = (self.dof_pos_limits[:, 1] - self.dof_pos_limits[:, 0]) * 0.5 * self.cfg.rewards.soft_dof_pos_limit
        self.soft_dof_pos_limits = torch.stack([mid - half, mid + half], dim=1)
        self.gravity_vec = torch.tensor([0.0, 0.0, -1.0], device=dev).repeat(n, 1)
        self.common_step_counter = 0
        self.bad_state_count = torch.zeros((), device=dev)
        self.extras: dict[str, Any] = {"episode": {}, "log": {}}
        self._update_state()

    # ------------------------------------------------------------------ physics
    def _physics(self) -> None:
        chain, w = self.chain, self.worlds
        w.step(lambda: chain.step(w.q, w.qd, self.chain_actions_wp, w.joint_f))

    def _capture(self) -> None:
        self.graph = None
        self._physics()  # warm-up: compiles kernels and sizes solver buffers
        use_graph = bool(self.cfg.sim.use_cuda_graph) and (self.wp_device.is_cuda or self.cfg.sim.solver == "mujoco")
        if use_graph:
            with wp.ScopedCapture(device=self.wp_device) as cap:
                self._physics()
            self.graph = cap.graph

    def simulate(self) -> None:
        """One control step of physics (graph replay when captured)."""
        if self.graph is not None:
            wp.capture_launch(self.graph)
        else:
            self._physics()

    # ------------------------------------------------------------------ VecEnv API
    def get_observations(self) -> TensorDict:
        """Current observations as a TensorDict with groups "policy" and "critic"."""
        return self.obs_buf

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Apply policy actions (N, D) for one control step."""
        clip = float(self.cfg.control.clip_actions)
        self.last_actions.copy_(self.actions)
        self.actions.copy_(torch.clamp(actions, -clip, clip))
        self.action_hist = torch.roll(self.action_hist, 1, dims=1)
        self.action_hist[:, 0] = self.actions
        self.applied_actions.copy_(self.action_hist[self.env_ids, self.action_delay])
        self.last_dof_vel.copy_(self.dof_vel)
        self.simulate()
        self.episode_length_buf += 1
        self.common_step_counter += 1
        self._update_state()
        domain_rand.push(self)
        self._check_termination()
        self._compute_reward()
        self._reset_done()
        self._compute_observations()
        self.extras["time_outs"] = self.time_out_buf
        return self.obs_buf, self.rew_buf, self.reset_buf, self.extras

    def reset(self) -> tuple[TensorDict, dict]:
        """Reset all environments."""
        self.reset_buf[:] = True
        self._reset_envs(self.reset_buf)
        self._update_state()
        self._compute_observations()
        return self.obs_buf, self.extras

    # ------------------------------------------------------------------ state
    def _update_state(self) -> None:
        """Derived state buffers (world -> base frame) from the Newton state; no side effects elsewhere."""
        q = self.joint_q
        self.base_pos = q[:, :3]
        self.base_quat = q[:, 3:7]
        self.base_lin_vel_w = self.joint_qd[:, :3]
        self.base_ang_vel_w = self.joint_qd[:, 3:6]
        self.base_lin_vel = quat_rotate_inverse(self.base_quat, self.base_lin_vel_w)
        self.base_ang_vel = quat_rotate_inverse(self.base_quat, self.base_ang_vel_w)
        self.projected_gravity = quat_rotate_inverse(self.base_quat, self.gravity_vec)
        self.roll, self.pitch = quat_to_roll_pitch(self.base_quat)
        self.foot_pos = self.body_q[:, self.foot_body_ids, :3]
        self.foot_contact = self.foot_force > 1.0

    def _check_termination(self) -> None:
        a = self.cfg.asset
        finite = torch.isfinite(self.joint_q).all(1) & torch.isfinite(self.joint_qd).all(1)
        exploding = (self.dof_vel.abs().amax(1) > a.max_joint_vel) | (self.base_lin_vel_w.norm(dim=1) > a.max_base_vel)
        self.bad_state_buf = ~finite | exploding
        fell = (self.base_pos[:, 2] < a.terminate_base_height) | (self.roll.abs() > a.terminate_tilt) | \
            (self.pitch.abs() > a.terminate_tilt)
        self.time_out_buf = self.episode_length_buf >= self.max_episode_length
        self.terminated_buf = fell | self.bad_state_buf
        self.reset_buf = self.terminated_buf | self.time_out_buf

    def _compute_reward(self) -> None:
        self.rew_buf.zero_()
        for name, scale in self.reward_scales.items():
            r = torch.nan_to_num(getattr(self, f"_reward_{name}")(), nan=0.0, posinf=0.0, neginf=0.0) * scale
            self.rew_buf += r
            self.episode_sums[name] += r
        if self.cfg.rewards.only_positive_rewards:
            self.rew_buf.clamp_(min=0.0)

    def _reset_done(self) -> None:
        done = self.reset_buf
        ep_s = float(self.cfg.env.episode_length_s)
        for name in self.reward_scales:
            self.last_episode_sums[name] = torch.where(done, self.episode_sums[name], self.last_episode_sums[name])
            self.extras["episode"][f"rew_{name}"] = self.last_episode_sums[name].mean() / ep_s
            self.episode_sums[name].masked_fill_(done, 0.0)
        self.bad_state_count += self.bad_state_buf.sum()
        self.extras["log"]["/sim/bad_state_resets"] = self.bad_state_count
        self._reset_envs(done)
        self._update_state()

    def _reset_envs(self, mask: torch.Tensor) -> None:
        """Reset the envs in ``mask`` (bool, N) to a randomised default state; device-only."""
        n, dev = self.num_envs, self.device
        init = self.cfg.init_state
        m = mask[:, None]
        u = lambda *shape: 2.0 * torch.rand(*shape, device=dev, generator=self.generator) - 1.0
        new_q = self.default_joint_q.clone()
        new_q[:, 7:] += init.joint_pos_noise * u(n, self.num_dof)
        new_q[:, 7:] = torch.clamp(new_q[:, 7:], self.dof_pos_limits[:, 0], self.dof_pos_limits[:, 1])
        new_q[:, 2] += init.base_height_noise * u(n)
        new_qd = torch.cat([init.base_lin_vel_noise * u(n, 3), init.base_ang_vel_noise * u(n, 3),
                            init.joint_vel_noise * u(n, self.num_dof)], dim=1)
        self.joint_q.copy_(torch.where(m, new_q, self.joint_q))
        self.joint_qd.copy_(torch.where(m, new_qd, torch.nan_to_num(self.joint_qd)))
        self.world_mask[:n] = mask
        self.worlds.reset_worlds(self.world_mask_wp)
        self.chain_mask.copy_(mask.to(torch.int32))
        self.chain.reset(self.chain_mask)
        for buf in (self.actions, self.last_actions, self.last_dof_vel):
            buf.masked_fill_(m, 0.0)
        self.action_hist.masked_fill_(mask[:, None, None], 0.0)
        self.episode_length_buf.masked_fill_(mask, 0)
        domain_rand.resample_on_reset(self, mask)

    # ------------------------------------------------------------------ observations
    def _compute_observations(self) -> None:
        groups = {}
        clip = float(self.cfg.normalization.clip_observations)
        for group in ("policy", "critic"):
            terms = []
            for name in getattr(self.cfg.observations, group):
                t = getattr(self, f"_obs_{name}")()
                if group == "policy":
                    t = self._add_noise(name, t)
                terms.append(t)
            groups[group] = torch.clamp(torch.nan_to_num(torch.cat(terms, dim=1)), -clip, clip)
        self.obs_buf = TensorDict(groups, batch_size=[self.num_envs], device=self.device)

    def _add_noise(self, name: str, t: torch.Tensor) -> torch.Tensor:
        nz = self.cfg.noise
        if not nz.add_noise or name not in nz.noise_scales:
            return t
        scale = float(nz.noise_scales[name]) * float(nz.noise_level) * self._obs_scale(name)
        return t + scale * (2.0 * torch.rand(t.shape, device=self.device, generator=self.generator) - 1.0)
