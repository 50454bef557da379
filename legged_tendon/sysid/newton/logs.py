"""Simulated whole-robot logs for the Newton replay's tests, benchmark and demos.

``record_crouch_log`` runs the biped_jump environment (nominal model, no randomisation, no noise)
under a scripted controller and records it with ``rl.rollout.record``: a sinusoidal crouch (knee
flexion with hip and ankle compensating) plus an ankle feedback on the base pitch that keeps the
robot upright (the open-loop crouch alone tips over after ~1.6 s). The logged joint targets
(q_target) are what the replay feeds back, so the feedback does not matter to it. The env's motor
strength can be set away from nominal so that a replay has something to identify.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from legged_tendon.envs.registry import make_env
from legged_tendon.measurements import Log
from legged_tendon.rl.play import eval_overrides
from legged_tendon.rl.rollout import record

CROUCH = (-0.5, 0.0, 0.0, 1.0, -0.5)   # hip_pitch, hip_roll, hip_yaw, knee_pitch, ankle_pitch per rad of crouch
ANKLE_TRIM = -0.05                     # rad, ankle offset that balances the default pose
PITCH_GAIN, PITCH_RATE_GAIN = 1.0, 0.1  # rad/rad and rad/(rad/s) of ankle feedback on the base pitch


def record_crouch_log(seconds: float = 3.0, strength: float = 0.9, amplitude: float = 0.3, frequency: float = 1.0,
                      device: str = "cpu", task: str = "biped_jump", seed: int = 0) -> Log:
    """A rollout log of ``seconds`` at the task's control rate (50 Hz for biped_jump).

    Args:
        seconds: log length, s.
        strength: motor strength factor of every motor during the rollout (the "true" parameter).
        amplitude: crouch depth, rad of knee flexion at the bottom.
        frequency: crouch frequency, Hz.
        device: torch/Warp device of the environment.
        task: registered task name.
        seed: env seed.

    Raises:
        ValueError: non-positive length or strength, or the robot fell (an env reset would cut the log).
    """
    if not seconds > 0 or not strength > 0:
        raise ValueError(f"record_crouch_log: seconds and strength must be > 0, got {seconds}, {strength}")
    o = eval_overrides(1, nominal=True)
    o.update({"env.episode_length_s": float(seconds) + 10.0, "init_state.joint_pos_noise": 0.0,
              "init_state.joint_vel_noise": 0.0, "init_state.base_lin_vel_noise": 0.0,
              "init_state.base_ang_vel_noise": 0.0})
    env, cfg = make_env(task, o, device=device, seed=seed)
    if cfg.control.control_type != "P":
        raise ValueError(f"record_crouch_log: task {task!r} is not position controlled")
    env.chain.strength.fill_(float(strength))
    scale = float(cfg.control.action_scale)
    crouch = torch.tensor(CROUCH * 2, device=env.device)
    ankle = torch.tensor((0.0, 0.0, 0.0, 0.0, 1.0) * 2, device=env.device)
    dt = env.dt

    def policy(_obs) -> torch.Tensor:
        t = float(env.episode_length_buf[0]) * dt
        depth = amplitude * 0.5 * (1.0 - math.cos(2.0 * math.pi * frequency * t))
        x, y, z, w = (float(v) for v in env.base_quat[0])
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
        trim = ANKLE_TRIM + PITCH_GAIN * pitch + PITCH_RATE_GAIN * float(env.base_ang_vel[0, 1])
        return ((depth * crouch + trim * ankle) / scale)[None]

    ro = record(env, policy, round(seconds / dt))
    if ro.done.any():
        raise ValueError(f"record_crouch_log: the robot fell at step {int(np.flatnonzero(ro.done[:, 0])[0])}")
    return ro.log(0, env.robot.name, env.joint_names, task=task, notes=f"crouch log, motor strength {strength:g}")
