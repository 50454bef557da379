"""A realistic sensor pipeline for generated logs: noise, quantisation, velocity filter, delay.

    encoders     position + Gaussian noise (sigma in LSB), then quantised to 2*pi / 2^bits
    velocities   backward difference of the quantised position, first-order low-pass (real-time
                 estimator), cutoff ``velocity_cutoff_hz``
    torques      tau_m (current sensing): Gaussian noise + ADC quantisation over +-1.25 peak;
                 tau_j (joint-torque sensor or estimate): Gaussian noise
    delay        every measured channel is logged ``delay_s`` late (whole samples; the command is not)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import lfilter

from legged_tendon.assets.actuator_params import ActuatorParams


@dataclass(frozen=True)
class SensorConfig:
    """Sensor pipeline parameters.

    Attributes:
        joint_bits, motor_bits: encoder resolution per revolution (joint absolute encoder, motor encoder).
        encoder_noise_lsb: Gaussian noise before quantisation, in LSB (>= 0.5 dithers the quantiser).
        tau_m_noise: current-sensing torque noise, N*m (std).
        tau_m_bits: ADC bits of the current measurement over +-1.25 peak torque.
        tau_j_noise: joint-torque sensor noise, N*m (std).
        velocity_cutoff_hz: cutoff of the real-time velocity filter, Hz.
        delay_s: sensor delay, s (rounded to whole samples).
    """

    joint_bits: int = 18
    motor_bits: int = 14
    encoder_noise_lsb: float = 1.0
    tau_m_noise: float = 0.1
    tau_m_bits: int = 12
    tau_j_noise: float = 0.3
    velocity_cutoff_hz: float = 60.0
    delay_s: float = 0.002

    def __post_init__(self) -> None:
        for name in ("joint_bits", "motor_bits", "tau_m_bits"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 4 <= v <= 32:
                raise ValueError(f"sensor.{name}: expected an integer in [4, 32], got {v!r}")
        for name in ("encoder_noise_lsb", "tau_m_noise", "tau_j_noise", "delay_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"sensor.{name}: expected a finite value >= 0, got {v!r}")
        if not self.velocity_cutoff_hz > 0:
            raise ValueError(f"sensor.velocity_cutoff_hz: expected > 0 Hz, got {self.velocity_cutoff_hz}")

    def lsb(self, bits: int) -> float:
        return 2.0 * math.pi / 2**bits

    def meta(self, dt: float, peak: np.ndarray) -> dict:
        """Description of the pipeline for the log's metadata (noise floors included)."""
        d = asdict(self)
        d["delay_s"] = round(self.delay_s / dt) * dt
        d["joint_lsb_rad"] = self.lsb(self.joint_bits)
        d["motor_lsb_rad"] = self.lsb(self.motor_bits)
        d["tau_m_lsb"] = (2.5 * np.asarray(peak) / 2**self.tau_m_bits).tolist()
        return d


def _quantise(x: np.ndarray, step: float | np.ndarray) -> np.ndarray:
    return np.round(x / step) * step


def _delay(x: np.ndarray, n: int) -> np.ndarray:
    if n == 0:
        return x
    return np.concatenate([np.repeat(x[:1], n, axis=0), x[:-n]], axis=0)


@dataclass
class NoiseDraws:
    """Pre-drawn standard-normal noise so that repeated evaluations of the pipeline agree."""

    q: np.ndarray
    m_pos: np.ndarray
    tau_m: np.ndarray
    tau_j: np.ndarray

    @classmethod
    def draw(cls, rng: np.random.Generator, shape: tuple[int, int]) -> NoiseDraws:
        return cls(*(rng.standard_normal(shape) for _ in range(4)))


def measure(cfg: SensorConfig, dt: float, q: np.ndarray, m_pos: np.ndarray, tau_m: np.ndarray, tau_j: np.ndarray,
            peak: np.ndarray, noise: NoiseDraws, qd0: np.ndarray, w0: np.ndarray) -> dict[str, np.ndarray]:
    """Measured channels (T, D) from true signals (qd0, w0: true initial velocities for the filters)."""
    lq, lm = cfg.lsb(cfg.joint_bits), cfg.lsb(cfg.motor_bits)
    qm = _quantise(q + cfg.encoder_noise_lsb * lq * noise.q, lq)
    mm = _quantise(m_pos + cfg.encoder_noise_lsb * lm * noise.m_pos, lm)
    a = math.exp(-2.0 * math.pi * cfg.velocity_cutoff_hz * dt)

    def vel(x: np.ndarray, v0: np.ndarray) -> np.ndarray:
        d = np.diff(x, axis=0, prepend=x[:1]) / dt
        d[0] = v0
        return lfilter([1.0 - a], [1.0, -a], d, axis=0, zi=(a * v0)[None, :])[0]

    step = 2.5 * np.asarray(peak) / 2**cfg.tau_m_bits
    out = {
        "q": qm,
        "qd": vel(qm, qd0),
        "m_pos": mm,
        "m_vel": vel(mm, w0),
        "tau_m": _quantise(tau_m + cfg.tau_m_noise * noise.tau_m, step),
        "tau_j": tau_j + cfg.tau_j_noise * noise.tau_j,
    }
    n = round(cfg.delay_s / dt)
    return {k: _delay(v, n) for k, v in out.items()}


def noise_floor(sensors: SensorConfig, params: ActuatorParams, num_legs: int = 2) -> dict[str, np.ndarray]:
    """Sensor-noise RMS per output column (D,): tau_m, tau_j (N*m) and enc_err (rad, motor side).

    tau_m: Gaussian noise plus ADC quantisation (step^2 / 12); tau_j: Gaussian noise; enc_err: motor
    encoder noise and quantisation plus the joint encoders' seen through A^T.
    """
    lq, lm = sensors.lsb(sensors.joint_bits), sensors.lsb(sensors.motor_bits)
    vq = (sensors.encoder_noise_lsb * lq) ** 2 + lq**2 / 12.0
    vm = (sensors.encoder_noise_lsb * lm) ** 2 + lm**2 / 12.0
    A = params.torque_map()
    peak = np.tile(params.peak_torque, num_legs)
    step = 2.5 * peak / 2**sensors.tau_m_bits
    enc = np.tile(vm + vq * (A**2).sum(axis=0), num_legs)
    return {"tau_m": np.sqrt(sensors.tau_m_noise**2 + step**2 / 12.0),
            "tau_j": np.full(peak.shape, sensors.tau_j_noise), "enc_err": np.sqrt(enc)}
