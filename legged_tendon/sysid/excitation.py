"""Scripted excitation for generated logs: prescribed joint motion plus motor-torque commands.

Choice (documented in docs/workbench.md): the joint motion is *prescribed* (an actuator test-bench
or a robot whose motion is given), not simulated from the torques. The actuator-domain replay takes
the measured motion as an input, so a prescribed motion loses nothing there, and it lets the
commands be chosen independently of the motion: torque sign and velocity sign decorrelate, which is
what separates friction from efficiency, slack from backlash and so on.

Motion per joint: a multisine (0.15-2.5 Hz) around the default pose, run through a time warp that
slows it to 8 % speed in a few segments (low-speed friction regime, slow reversals) and speeds it up
3.5 times in others (motor speeds up to about a third of the no-load speed: torque-speed limit).
Commands per motor (fraction of the motor's peak torque): a multisine (0.2-6 Hz), random steps held
0.1-0.4 s, and a component along the motor velocity that drives the motor in its driving quadrant,
strongest in the fast segments (torque-speed limit); limited to 0.95 of the peak torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES, RobotParams

CMD_LIMIT = 0.95  # commands stay within this fraction of the motor peak torque


@dataclass(frozen=True)
class ExcitationConfig:
    """Scripted excitation.

    Attributes:
        duration: s.
        rate_hz: sample rate, Hz.
        motion_amplitude: peak joint excursion around the default pose, rad.
        motion_band: multisine band of the motion, Hz.
        slow_share: share of the time spent in slow segments (0..0.5).
        slow_speed: speed factor of the slow segments.
        fast_share: share of the time spent in fast segments (0..0.5).
        fast_speed: speed factor of the fast segments.
        cmd_band: multisine band of the commands, Hz.
        cmd_multisine, cmd_steps, cmd_velocity: weights of the command components (fractions of the
            motor peak torque).
    """

    duration: float = 12.0
    rate_hz: float = 500.0
    motion_amplitude: float = 0.35
    motion_band: tuple[float, float] = (0.15, 2.5)
    slow_share: float = 0.25
    slow_speed: float = 0.08
    fast_share: float = 0.3
    fast_speed: float = 3.5
    cmd_band: tuple[float, float] = (0.2, 6.0)
    cmd_multisine: float = 0.35
    cmd_steps: float = 0.35
    cmd_velocity: float = 0.5

    def __post_init__(self) -> None:
        if not (self.duration > 0 and self.rate_hz > 0):
            raise ValueError(f"excitation: duration and rate_hz must be > 0, got {self.duration}, {self.rate_hz}")
        if self.duration * self.rate_hz < 200:
            raise ValueError(f"excitation: {self.duration:g} s at {self.rate_hz:g} Hz gives fewer than 200 samples")
        if not (0 <= self.slow_share <= 0.5 and 0 <= self.fast_share <= 0.5):
            raise ValueError(f"excitation: slow_share and fast_share must be in 0..0.5, got "
                             f"{self.slow_share}, {self.fast_share}")
        if not (0 < self.slow_speed <= 1 <= self.fast_speed <= 5):
            raise ValueError(f"excitation: need 0 < slow_speed <= 1 <= fast_speed <= 5, got "
                             f"{self.slow_speed}, {self.fast_speed}")
        if not 0 < self.motion_amplitude <= 1.0:
            raise ValueError(f"excitation.motion_amplitude: expected (0, 1] rad, got {self.motion_amplitude}")


def _multisine(t: np.ndarray, band: tuple[float, float], n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Unit-peak multisine and its derivative w.r.t. its argument."""
    f = np.geomspace(band[0], band[1], n) * rng.uniform(0.9, 1.1, n)
    ph = rng.uniform(0, 2 * np.pi, n)
    amp = 1.0 / np.sqrt(f / f[0])
    x = (amp * np.sin(2 * np.pi * f * t[:, None] + ph)).sum(axis=1)
    dx = (amp * 2 * np.pi * f * np.cos(2 * np.pi * f * t[:, None] + ph)).sum(axis=1)
    s = np.abs(x).max()
    return x / s, dx / s


def _time_warp(t: np.ndarray, cfg: ExcitationConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Warped time tau(t) and speed dtau/dt with slow and fast segments (smooth transitions).

    The log is cut into periods of about 2 s; each has one slow segment in its first half and one fast
    segment in its second half (random position inside the half).
    """
    speed = np.ones_like(t)
    n_seg = max(1, round(cfg.duration / 2.0))
    period = cfg.duration / n_seg
    for share, factor, half in ((cfg.slow_share, cfg.slow_speed, 0), (cfg.fast_share, cfg.fast_speed, 1)):
        if share <= 0:
            continue
        seg = share * period
        starts = (np.arange(n_seg) + 0.5 * half + rng.uniform(0.05, 0.45, n_seg)) * period - seg / 2
        ramp = min(0.15, seg / 4)
        for s0 in starts:
            up = np.clip((t - s0) / ramp, 0, 1)
            down = np.clip((s0 + seg - t) / ramp, 0, 1)
            w = 0.5 - 0.5 * np.cos(np.pi * np.minimum(up, down))
            speed = speed + (factor - 1.0) * w
    dt = t[1] - t[0]
    tau = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    return tau, speed


def _steps(T: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    out = np.empty(T)
    i = 0
    while i < T:
        n = int(rng.uniform(0.1, 0.4) / dt) + 1
        out[i: i + n] = rng.uniform(-1, 1)
        i += n
    return out


def default_pose(robot: RobotParams) -> np.ndarray:
    """(D,) default joint angles, rad, left leg then right."""
    return np.array([robot.default_angle(leg, j) for leg in LEG_NAMES for j in JOINT_NAMES])


def joint_ranges(robot: RobotParams) -> np.ndarray:
    """(D, 2) joint ranges, rad."""
    return np.array([robot.joint_range(leg, j) for leg in LEG_NAMES for j in JOINT_NAMES])


def excitation(cfg: ExcitationConfig, params: ActuatorParams, robot: RobotParams, rng: np.random.Generator
               ) -> dict[str, np.ndarray]:
    """Time (T,), joint motion q, qd (T, D) in rad, rad/s and commands tau_cmd (T, D) in N*m."""
    dt = 1.0 / cfg.rate_hz
    T = round(cfg.duration * cfg.rate_hz)
    t = np.arange(T) * dt
    q0 = default_pose(robot)
    rng_lim = joint_ranges(robot)
    D = q0.shape[0]
    M = params.joints_per_leg
    tau_w, speed = _time_warp(t, cfg, rng)
    q = np.empty((T, D))
    qd = np.empty((T, D))
    for d in range(D):
        x, dx = _multisine(tau_w, cfg.motion_band, 5, rng)
        lo, hi = rng_lim[d]
        amp = min(cfg.motion_amplitude, 0.9 * (q0[d] - lo), 0.9 * (hi - q0[d]))
        q[:, d] = q0[d] + amp * x
        qd[:, d] = amp * dx * speed
    A = params.torque_map()
    L = D // M
    w_m = np.einsum("ji,tlj->tli", A, qd.reshape(T, L, M)).reshape(T, D)
    peak = np.tile(params.peak_torque, L)
    tau = np.empty((T, D))
    w_ref = np.maximum(np.quantile(np.abs(w_m), 0.9, axis=0), 1e-6)
    fast = np.clip((speed - 1.0) / max(cfg.fast_speed - 1.0, 1e-9), 0.0, 1.0)
    env = 0.3 + 0.7 * fast
    for d in range(D):
        ms, _ = _multisine(t, cfg.cmd_band, 8, rng)
        vel = np.tanh(2.0 * w_m[:, d] / w_ref[d]) * env
        mix = cfg.cmd_multisine * ms + cfg.cmd_steps * _steps(T, dt, rng) + cfg.cmd_velocity * vel
        tau[:, d] = peak[d] * np.clip(mix, -CMD_LIMIT, CMD_LIMIT)
    return {"time": t, "q": q, "qd": qd, "tau_cmd": tau}
