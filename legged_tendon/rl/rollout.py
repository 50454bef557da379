"""Roll a policy out in an environment and record per-sample channels (the measurement log schema).

Recording stays on the device (preallocated (T, N, ...) buffers); one host transfer at the end.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from legged_tendon.measurements import CTRL_Q, CTRL_QD, REPLAY_INVALID, Log, make_meta

# log channel -> how to read it from the env after a step
_CHANNELS: dict[str, Callable] = {
    "q": lambda e: e.dof_pos,
    "qd": lambda e: e.dof_vel,
    # the controller's view: the joint state the actuator chain read at the control step's last substep
    # (the chain's motor channels below belong to it; the workbench replays rollouts with these)
    CTRL_Q: lambda e: e.act["q_meas"],
    CTRL_QD: lambda e: e.act["qd_meas"],
    "m_pos": lambda e: e.act["m_pos"],
    "m_vel": lambda e: e.act["m_vel"],
    "m_target": lambda e: e.act["m_target"],
    "q_target": lambda e: e.act["q_target"],
    "tau_cmd": lambda e: e.act["tau_cmd"],
    "tau_m": lambda e: e.act["tau_m_meas"],  # the current sensor's view (the applied torque less cogging ...)
    "tau_j": lambda e: e.act["tau_j_meas"],         # the joint-torque sensor's reading (the log is a measurement)
    "x_tau_j_applied": lambda e: e.act["tau_j"],    # the joint torque the physics received
    "x_tau_m_enc": lambda e: e.act["tau_m_enc"],    # the applied motor torque the logged encoder reading reflects
    "tau_j_safe": lambda e: e.act["tau_j_safe"],
    "tau_j_safe_lo": lambda e: e.act["tau_j_safe_lo"],  # the safe interval's lower end (-tau_j_safe if symmetric)
    "tau_m_bound": lambda e: e.act["tau_m_bound"],
    "tau_m_bound_lo": lambda e: e.act["tau_m_bound_lo"],
    "actions": lambda e: e.actions,
    "base_pos": lambda e: e.base_pos,
    "base_quat": lambda e: e.base_quat,
    "base_lin_vel": lambda e: e.base_lin_vel_w,
    "base_ang_vel": lambda e: e.base_ang_vel_w,
    "foot_force": lambda e: e.foot_force,
    "contact": lambda e: e.foot_contact.float(),
    "x_foot_z": lambda e: e.foot_pos[:, :, 2],
}


@dataclass
class Rollout:
    """Recorded channels as numpy arrays (T, N, width), plus episode-end flags (T, N) and body poses."""

    channels: dict[str, np.ndarray]
    done: np.ndarray
    terminated: np.ndarray
    body_q: np.ndarray | None
    dt: float
    stand_height: float

    @property
    def num_steps(self) -> int:
        return self.done.shape[0]

    def log(self, env_index: int, robot: str, joint_names: list[str], **meta) -> Log:
        """The measurement Log of one env (time from 0 at the first recorded step). The first sample and the
        two samples at every reset (they mix two episodes, and the chain's memory restarts) are flagged in
        ``x_replay_invalid``."""
        t = np.arange(self.num_steps) * self.dt
        ch = {"time": t}
        ch.update({k: np.asarray(v[:, env_index], dtype=np.float64) for k, v in self.channels.items()})
        bad = np.zeros(self.num_steps)
        bad[0] = 1.0
        for k in np.flatnonzero(self.done[:, env_index]):
            bad[k:k + 2] = 1.0
        ch[REPLAY_INVALID] = bad
        return Log(ch, make_meta(robot, 1.0 / self.dt, joint_names, source="play", env_index=env_index, **meta))


@torch.inference_mode()
def record(env, policy: Callable[[object], torch.Tensor], num_steps: int, record_bodies: bool = False) -> Rollout:
    """Run ``num_steps`` control steps with ``policy(obs) -> actions`` and record every channel."""
    n = env.num_envs
    channels = dict(_CHANNELS)
    if env.cfg.control.control_type != "P":  # position targets exist only for P control
        channels.pop("q_target")
        channels.pop("m_target")
    bufs = {k: torch.zeros((num_steps,) + tuple(f(env).shape), device=env.device) for k, f in channels.items()}
    done = torch.zeros((num_steps, n), dtype=torch.bool, device=env.device)
    term = torch.zeros_like(done)
    bodies = torch.zeros((num_steps,) + tuple(env.body_q.shape), device=env.device) if record_bodies else None
    obs = env.get_observations()
    for t in range(num_steps):
        obs, _, dones, _ = env.step(policy(obs))
        # the channels after a reset show the new episode; flag the step so metrics can cut there
        for k, f in channels.items():
            bufs[k][t] = f(env)
        done[t] = dones
        term[t] = env.terminated_buf & ~env.time_out_buf
        if bodies is not None:
            bodies[t] = env.body_q
    return Rollout({k: v.cpu().numpy() for k, v in bufs.items()}, done.cpu().numpy(), term.cpu().numpy(),
                   bodies.cpu().numpy() if bodies is not None else None, env.dt, env.base_init_height)
