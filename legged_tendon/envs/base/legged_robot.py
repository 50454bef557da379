"""LeggedRobot: rsl-rl-lib VecEnv of N Newton worlds with the actuator model in the loop.

step(actions):  random pool refresh -> pushes (every push interval) -> clip, non-finite guard ->
[Warp graph: action stage (delay) -> substeps x (actuator chain -> Newton step) -> foot forces] ->
[post-physics (torch.compile'd on CUDA; optionally a torch CUDA graph): state buffers -> terminations ->
rewards -> resets of done envs -> observations]. Everything stays on the device and every buffer is
written in place; nothing in step() reads back to the host.

The robot set-up comes from the config (``setup.RobotSetup``): the actuator file (``actuator.file``) and
its ``[[effects]]``, simulated by the chain (``actuator.warp_chain.WarpChain``). Observation terms are
``_obs_<name>`` methods (``observations.py``) and reward terms ``_reward_<name>`` methods
(``rewards.py``); the config lists term names, scales and noise by name, and unknown names fail at
construction. Domain randomisation is an object the env holds (``domain_rand.DomainRandomization``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch
import warp as wp
from tensordict import TensorDict

from legged_tendon.actuator.warp_chain import WarpChain
from legged_tendon.envs.base.config import Cfg, ConfigError
from legged_tendon.envs.base.domain_rand import DomainRandomization
from legged_tendon.envs.base.math_utils import quat_rotate_inverse, quat_to_roll_pitch
from legged_tendon.envs.base.observations import BaseObservations, check_obs_names, obs_layout
from legged_tendon.envs.base.post_physics import PostPhysics
from legged_tendon.envs.base.random_pool import RandomPool
from legged_tendon.envs.base.rewards import BaseRewards
from legged_tendon.envs.base.setup import RobotSetup
from legged_tendon.envs.base.train_metrics import TrainMetrics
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

    Time steps: ``physics_dt`` (the physics substep, s) and ``control_dt`` (the policy step, s; also
    ``dt``, legged_gym's name).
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
        self.setup = RobotSetup.from_cfg(cfg)
        self.physics_dt, self.control_dt = self.setup.physics_dt, self.setup.control_dt
        self.max_episode_length = int(math.ceil(cfg.env.episode_length_s / self.control_dt))
        self.robot = self.setup.robot
        self.joint_names = list(self.setup.joint_names)
        self.num_actions = self.num_dof = len(self.joint_names)
        self._check_rewards()
        check_obs_names(type(self), cfg.observations)  # before anything is built
        self._build_sim()
        self.dr = DomainRandomization(cfg.domain_rand, self)
        self._build_chain()
        self._alloc_buffers()
        self.dr.on_startup()
        self._alloc_obs_and_pool()
        self._capture()
        self.post = PostPhysics(self)
        self.reset()
        self.post.setup()

    @property
    def dt(self) -> float:
        """Policy step, s (legged_gym's name for ``control_dt``)."""
        return self.control_dt

    @property
    def base_init_height(self) -> float:
        """Base height the worlds start at, m."""
        return self.setup.base_height

    # ------------------------------------------------------------------ construction
    def _check_rewards(self) -> None:
        self.reward_scales = {}
        for name, scale in self.cfg.rewards.scales.items():
            if not hasattr(self, f"_reward_{name}"):
                raise ConfigError(f"rewards.scales: no method _reward_{name} for reward {name!r} "
                                  f"(known: {sorted(self.reward_terms())})")
            if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale):
                raise ConfigError(f"rewards.scales.{name}: expected a finite number, got {scale!r}")
            if scale != 0.0:
                self.reward_scales[name] = float(scale) * self.control_dt

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps since each env's reset (N,). Assigning (rsl_rl's random initial lengths) copies in place,
        so a captured graph keeps seeing the same buffer."""
        return self._episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        if getattr(self, "_episode_length_buf", None) is None:
            self._episode_length_buf = value
        else:
            self._episode_length_buf.copy_(value)

    @classmethod
    def observation_terms(cls) -> list[str]:
        """Names of all observation terms this environment class provides."""
        return [n[5:] for n in dir(cls) if n.startswith("_obs_")]

    @classmethod
    def reward_terms(cls) -> list[str]:
        """Names of all reward terms this environment class provides."""
        return [n[8:] for n in dir(cls) if n.startswith("_reward_")]

    def _build_sim(self) -> None:
        c, s = self.cfg, self.setup
        settings = SimSettings(control_dt=s.control_dt, substeps=s.decimation, solver=c.sim.solver,
                               iterations=c.sim.iterations, ls_iterations=c.sim.ls_iterations,
                               njmax=c.sim.njmax, nconmax=c.sim.nconmax, cone=c.sim.cone,
                               deterministic=bool(c.sim.deterministic))
        ground_mu = c.domain_rand.friction_range[0] if c.domain_rand.randomize_friction else None
        self.worlds = RobotWorlds(s.mjcf_path, self.num_envs, s.default_q, s.base_height, settings, self.wp_device,
                                  tuple(c.asset.foot_bodies), ground_friction=ground_mu)
        if self.worlds.joint_names != self.joint_names:
            raise ConfigError(f"asset: Newton's joint order {self.worlds.joint_names} differs from {self.joint_names}")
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
        self.chain = WarpChain(self.setup.spec, self.num_envs, self.wp_device, dt=self.physics_dt,
                               max_action_delay=self.dr.max_action_delay)
        self.act = {name: wp.to_torch(buf) for name, buf in self.chain.buffers.items()}
        self.act_penalty = wp.to_torch(self.chain.penalty)
        self.chain_lam, self.chain_K = wp.to_torch(self.chain.lam), wp.to_torch(self.chain.K)
        self.nonfinite_actions = wp.to_torch(self.chain.nonfinite_actions)

    def _alloc_buffers(self) -> None:
        n, d, dev = self.num_envs, self.num_dof, self.device
        z = lambda *s: torch.zeros(*s, device=dev)
        self.actions, self.last_actions = z(n, d), z(n, d)
        self._actions_wp = wp.from_torch(self.actions)
        self.last_dof_vel = z(n, d)
        self._actions_in = z(n, d)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.reset_buf = torch.ones(n, dtype=torch.bool, device=dev)
        self.time_out_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.terminated_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.bad_state_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.rew_buf = z(n)
        self.episode_sums = {k: z(n) for k in self.reward_scales}
        self.last_episode_sums = {k: z(n) for k in self.reward_scales}
        self.finished_once = torch.zeros(n, dtype=torch.bool, device=dev)  # env completed >= 1 episode
        self.world_mask = torch.zeros(n + 1, dtype=torch.bool, device=dev)
        self.world_mask_wp = wp.from_torch(self.world_mask, dtype=wp.bool)
        self.chain_mask = torch.zeros(n, dtype=torch.int32, device=dev)
        s = self.setup
        self.default_dof_pos = torch.tensor(s.default_q, dtype=torch.float32, device=dev)
        self.dof_pos_limits = torch.tensor(s.joint_limits, dtype=torch.float32, device=dev)
        mid = self.dof_pos_limits.mean(1)
        half = (self.dof_pos_limits[:, 1] - self.dof_pos_limits[:, 0]) * 0.5 * self.cfg.rewards.soft_dof_pos_limit
        self.soft_dof_pos_limits = torch.stack([mid - half, mid + half], dim=1)
        self.gravity_vec = torch.tensor([0.0, 0.0, -1.0], device=dev).repeat(n, 1)
        init = self.cfg.init_state
        self._base_vel_noise = torch.tensor([init.base_lin_vel_noise] * 3 + [init.base_ang_vel_noise] * 3, device=dev)
        self.common_step_counter = 0
        self.bad_state_count = torch.zeros((), device=dev)
        self.nonfinite_action_steps = torch.zeros((), device=dev)  # env-steps whose action had a non-finite entry
        self.nonfinite_action_steps_per_env = torch.zeros(n, dtype=torch.long, device=dev)  # the same, per env
        self.train_metrics = TrainMetrics(n, dev)  # the paper's metrics for tensorboard (over-bound share, ...)
        # derived state (written in place by _update_state)
        q, qd = self.joint_q, self.joint_qd
        self.base_pos, self.base_quat = q[:, :3], q[:, 3:7]
        self.base_lin_vel_w, self.base_ang_vel_w = qd[:, :3], qd[:, 3:6]
        self.base_lin_vel, self.base_ang_vel, self.projected_gravity = z(n, 3), z(n, 3), z(n, 3)
        self.roll, self.pitch = z(n), z(n)
        self.foot_pos = z(n, len(self.foot_body_ids), 3)
        self._foot_ids = torch.tensor(self.foot_body_ids, dtype=torch.long, device=dev)
        # index tensors used inside the step: no host lists there
        names = self.joint_names
        # the robot's tendon joints (from the file, whatever the chain model: the critic's actuator_params term
        # has the same width for the coupled and the direct model, so policies move between them)
        tendon = [i for i in range(s.spec.M) if s.spec.params.tendon_stage[i] > 0]
        self.idx = {"hip_roll_yaw": torch.tensor([i for i, nm in enumerate(names) if nm.endswith(("hip_roll", "hip_yaw"))],
                                                 device=dev),
                    "tendon": torch.tensor(tendon, dtype=torch.long, device=dev)}  # tendon joints of the first leg
        self.foot_contact = torch.zeros(n, self.worlds.num_feet, dtype=torch.bool, device=dev)
        # "log": counters since the env was built (totals over the envs; the Runner hands them to rsl-rl-lib's
        # logger with "episode", so they reach tensorboard under these tags); "nonfinite_action_steps_per_env":
        # (N,) per env, sums to "/actuator/nonfinite_action_steps"
        self.extras: dict[str, Any] = {"episode": {f"rew_{k}": torch.zeros((), device=dev) for k in self.episode_sums},
                                       "log": {"/sim/bad_state_resets": self.bad_state_count,
                                               "/actuator/nonfinite_action_steps": self.nonfinite_action_steps,
                                               **self.train_metrics.log},
                                       "nonfinite_action_steps_per_env": self.nonfinite_action_steps_per_env,
                                       "time_outs": self.time_out_buf}
        self._update_state()

    def _alloc_obs_and_pool(self) -> None:
        """Random pool layout and observation buffers (needs the obs terms' widths)."""
        n, d, dev = self.num_envs, self.num_dof, self.device
        self.obs = obs_layout(self, self.cfg.observations)
        self.pool = RandomPool(n, dev, self.generator)
        for name, width in (("reset_q", d), ("reset_z", 1), ("reset_qd", 6 + d)):
            self.pool.reserve(name, width)
        self.dr.reserve(self.pool, d)
        for name in self.obs.groups["policy"]:
            self.pool.reserve(f"noise_{name}", self.obs.width[name])
        self.pool.finalize()
        z = lambda *s: torch.zeros(*s, device=dev)
        self.obs_buf = TensorDict({g: z(n, self.obs.group_width(g)) for g in self.obs.groups}, batch_size=[n],
                                  device=dev)
        self._obs_out = {g: self.obs_buf[g] for g in self.obs.groups}  # the TensorDict's own tensors

    # ------------------------------------------------------------------ physics
    def _physics(self) -> None:
        chain, w = self.chain, self.worlds
        chain.action_stage(self._actions_wp)
        w.step(lambda: chain.step(w.q, w.qd, chain.delayed_actions, w.joint_f))

    def _capture(self) -> None:
        self.graph = None
        self._physics()  # warm-up: compiles kernels and sizes solver buffers (reset() undoes its state)
        use_graph = bool(self.cfg.sim.use_cuda_graph) and (self.wp_device.is_cuda or self.cfg.sim.solver == "mujoco")
        if use_graph:
            with wp.ScopedCapture(device=self.wp_device) as cap:
                self._physics()
            self.graph = cap.graph

    def _snapshot(self) -> dict[str, torch.Tensor]:
        return {"q": self.joint_q.clone(), "qd": self.joint_qd.clone(), "len": self.episode_length_buf.clone()}

    def _restore(self, saved: dict[str, torch.Tensor]) -> None:
        """Back to the state of ``saved`` after a reset of every env; episode bookkeeping cleared."""
        self.joint_q.copy_(saved["q"])
        self.joint_qd.copy_(saved["qd"])
        self.episode_length_buf.copy_(saved["len"])
        for d in (self.episode_sums, self.last_episode_sums, self.extras["episode"]):
            for v in d.values():
                v.zero_()
        self.finished_once.zero_()
        self.bad_state_count.zero_()
        self.nonfinite_action_steps.zero_()
        self.nonfinite_action_steps_per_env.zero_()
        self.train_metrics.clear()
        self.reset()

    @property
    def post_graph(self) -> Any:
        """The captured post-physics CUDA graph (None: not captured)."""
        return self.post.graph

    @property
    def post_compiled(self) -> bool:
        """Whether the post-physics torch work runs torch.compile'd."""
        return self.post.compiled

    def simulate(self) -> None:
        """One control step of physics (graph replay when captured)."""
        if self.graph is not None:
            wp.capture_launch(self.graph)
        else:
            self._physics()

    # ------------------------------------------------------------------ VecEnv API
    def get_observations(self) -> TensorDict:
        """Current observations (a copy) as a TensorDict with groups "policy" and "critic"."""
        return self.obs_buf.clone()

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Apply policy actions (N, D) for one control step."""
        for _, phase in self.step_phases(actions):
            out = phase()
        return out

    def step_phases(self, actions: torch.Tensor) -> list[tuple[str, Any]]:
        """The phases of ``step`` in order, as (name, callable); ``step`` runs exactly these (profilers time
        them one by one). The last returns step's result."""
        return [("pre", lambda: self._step_pre(actions)), ("physics", self._step_physics),
                ("post", self.post.run), ("outputs", self._step_outputs)]

    def _step_pre(self, actions: torch.Tensor) -> None:
        self.pool.refresh()
        self._actions_in.copy_(actions)
        self.dr.on_step(self.common_step_counter)
        self._pre_physics()

    def _step_physics(self) -> None:
        self.simulate()
        self.common_step_counter += 1

    def _step_outputs(self) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        # copies: the env reuses its buffers in place next step, while rsl_rl keeps references
        # (PPO.act stores the observation TensorDict before the step that would overwrite it)
        return self.obs_buf.clone(), self.rew_buf.clone(), self.reset_buf.clone(), self.extras

    def _pre_physics(self) -> None:
        """Clip the actions; a non-finite entry becomes 0 (the default pose for P control, no torque for T:
        the safe command when the policy's output is broken) and the env-step is counted (in total and per env:
        the chain never sees a non-finite action here, so its own per-env count stays 0)."""
        clip = float(self.cfg.control.clip_actions)
        self.last_actions.copy_(self.actions)
        bad = ~torch.isfinite(self._actions_in)
        bad_env = bad.any(1)
        self.nonfinite_action_steps += bad_env.sum()
        self.nonfinite_action_steps_per_env += bad_env
        torch.clamp(torch.where(bad, 0.0, self._actions_in), -clip, clip, out=self.actions)
        self.last_dof_vel.copy_(self.dof_vel)

    def _post_physics(self) -> None:
        """Torch part (state, terminations, rewards, reset writes) -> Warp resets -> observations."""
        self.post.run_eager()

    def _post_torch(self) -> None:
        self._episode_length_buf.add_(1)
        self._update_state()
        self._check_termination()
        self._compute_reward()
        self.train_metrics.update(self.act, self.base_pos[:, 2] - self.base_init_height, self.reset_buf)
        self._reset_done()

    def _post_obs(self) -> None:
        self._update_state()
        self._compute_observations()

    def reset(self) -> tuple[TensorDict, dict]:
        """Reset all environments."""
        self.reset_buf.fill_(True)
        self._reset_envs(self.reset_buf)
        self._update_state()
        self._compute_observations()
        return self.obs_buf.clone(), self.extras

    # ------------------------------------------------------------------ state
    def _update_state(self) -> None:
        """Derived state buffers (world -> base frame) from the Newton state, written in place."""
        self.base_lin_vel.copy_(quat_rotate_inverse(self.base_quat, self.base_lin_vel_w))
        self.base_ang_vel.copy_(quat_rotate_inverse(self.base_quat, self.base_ang_vel_w))
        self.projected_gravity.copy_(quat_rotate_inverse(self.base_quat, self.gravity_vec))
        roll, pitch = quat_to_roll_pitch(self.base_quat)
        self.roll.copy_(roll)
        self.pitch.copy_(pitch)
        self.foot_pos.copy_(self.body_q.index_select(1, self._foot_ids)[:, :, :3])
        torch.gt(self.foot_force, 1.0, out=self.foot_contact)

    def _check_termination(self) -> None:
        a = self.cfg.asset
        finite = torch.isfinite(self.joint_q).all(1) & torch.isfinite(self.joint_qd).all(1)
        exploding = (self.dof_vel.abs().amax(1) > a.max_joint_vel) | (self.base_lin_vel_w.norm(dim=1) > a.max_base_vel)
        self.bad_state_buf.copy_(~finite | exploding)
        fell = (self.base_pos[:, 2] < a.terminate_base_height) | (self.roll.abs() > a.terminate_tilt) | \
            (self.pitch.abs() > a.terminate_tilt)
        self.time_out_buf.copy_(self.episode_length_buf >= self.max_episode_length)
        self.terminated_buf.copy_(fell | self.bad_state_buf)
        self.reset_buf.copy_(self.terminated_buf | self.time_out_buf)

    def _compute_reward(self) -> None:
        self.rew_buf.zero_()
        for name, scale in self.reward_scales.items():
            r = torch.nan_to_num(getattr(self, f"_reward_{name}")(), nan=0.0, posinf=0.0, neginf=0.0) * scale
            self.rew_buf += r
            self.episode_sums[name] += r
        if self.cfg.rewards.only_positive_rewards:
            self.rew_buf.clamp_(min=0.0)

    def _reset_done(self) -> None:
        """Episode bookkeeping of the envs that are done, then their reset writes (torch part)."""
        done = self.reset_buf
        ep_s = float(self.cfg.env.episode_length_s)
        self.finished_once |= done
        count = self.finished_once.sum().clamp(min=1)
        for name in self.reward_scales:  # mean of the last completed episode of the envs that completed one
            self.last_episode_sums[name].copy_(torch.where(done, self.episode_sums[name], self.last_episode_sums[name]))
            self.extras["episode"][f"rew_{name}"].copy_(self.last_episode_sums[name].sum() / count / ep_s)
            self.episode_sums[name].masked_fill_(done, 0.0)
        self.bad_state_count += self.bad_state_buf.sum()
        self._reset_torch(done)

    def _reset_envs(self, mask: torch.Tensor) -> None:
        """Reset the envs in ``mask`` (bool, N) to a randomised default state; device-only."""
        self._reset_torch(mask)
        self._reset_warp(mask)

    def _reset_torch(self, mask: torch.Tensor) -> None:
        """The torch part of a reset: new joint state, masks for the Warp part, buffers, domain randomisation."""
        init = self.cfg.init_state
        m = mask[:, None]
        pool = self.pool
        new_q = self.default_joint_q.clone()
        new_q[:, 7:] += init.joint_pos_noise * pool.sym("reset_q")
        new_q[:, 7:] = torch.clamp(new_q[:, 7:], self.dof_pos_limits[:, 0], self.dof_pos_limits[:, 1])
        new_q[:, 2] += init.base_height_noise * pool.sym("reset_z")[:, 0]
        rq = pool.sym("reset_qd")
        new_qd = torch.cat([self._base_vel_noise * rq[:, :6], init.joint_vel_noise * rq[:, 6:]], dim=1)
        self.joint_q.copy_(torch.where(m, new_q, self.joint_q))
        self.joint_qd.copy_(torch.where(m, new_qd, self.joint_qd))
        self.world_mask[: self.num_envs] = mask
        self.chain_mask.copy_(mask.to(torch.int32))
        for buf in (self.actions, self.last_actions, self.last_dof_vel):
            buf.masked_fill_(m, 0.0)
        self._episode_length_buf.masked_fill_(mask, 0)
        self.dr.on_reset(mask)

    def _reset_warp(self, mask: torch.Tensor) -> None:
        """The Warp part of a reset (after ``_reset_torch`` wrote the masks): solver buffers and forward
        kinematics of the masked worlds, the actuator chain's memory (torque, effect states, action delay)."""
        self.worlds.reset_worlds(self.world_mask_wp)
        self.chain.reset(self.chain_mask)

    # ------------------------------------------------------------------ observations
    def _compute_observations(self) -> None:
        o = self.obs
        noisy = o.add_noise and o.noise_level > 0.0
        for group, names in o.groups.items():
            terms = []
            for name in names:
                t = getattr(self, f"_obs_{name}")()
                if group == "policy" and noisy and o.noise[name] > 0.0:
                    t = t + (o.noise[name] * o.noise_level) * self.pool.sym(f"noise_{name}")
                if o.scale[name] != 1.0:
                    t = t * o.scale[name]
                terms.append(t)
            out = torch.nan_to_num(torch.cat(terms, dim=1), nan=0.0, posinf=o.clip, neginf=-o.clip)
            self._obs_out[group].copy_(out.clamp(-o.clip, o.clip))
