"""The result of a multiple-shooting replay (``sysid.newton.backend``): predictions of every candidate,
per-window trajectories, costs, and the helpers that turn simulator states into output channels."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from legged_tendon.sysid.newton.candidates import CandidateScores
from legged_tendon.sysid.replay import Prediction

JOINT_UNITS = {"q": "rad", "qd": "rad/s"}
BASE_UNITS = {"base_pos": "m", "base_rpy": "rad", "base_lin_vel": "m/s", "base_ang_vel": "rad/s"}
XYZ = ("x", "y", "z")


@dataclass
class ShootingResult:
    """Multiple-shooting replay of one log for C candidates.

    Attributes:
        candidates: the candidates as given (C).
        k: samples per window; window_starts: (W,) first sample of each window.
        horizon: (T,) samples since the window's start (0: the measurement itself).
        time: (T,) s; joint_names: D names.
        measured: channel -> (T, width); predicted: channel -> (C, T, width) (see module doc).
        windows_q, windows_qd: (C, W, k + 1, 7 + D) / (6 + D) simulator states per window; [:, :, 0]
            is the state read back after the reset.
        splits: "train" / "held" -> (T,) masks; phases: (T,) labels.
        wall_s: seconds of the replay itself (per-batch set-up, simulation, read-back; building the
            simulator the first time is not included).
        command_timing, control_type, substeps: what was used.
    """

    candidates: list[dict]
    k: int
    window_starts: np.ndarray
    horizon: np.ndarray
    time: np.ndarray
    joint_names: tuple[str, ...]
    measured: dict[str, np.ndarray]
    predicted: dict[str, np.ndarray]
    windows_q: np.ndarray
    windows_qd: np.ndarray
    splits: dict[str, np.ndarray]
    phases: np.ndarray
    wall_s: float
    command_timing: str
    control_type: str
    substeps: int
    cost_channels: tuple[str, ...] = field(default=("q", "qd"))

    @property
    def num_candidates(self) -> int:
        return len(self.candidates)

    def prediction(self, candidate: int = 0, part: str = "joints") -> Prediction:
        """Prediction of one candidate: part "joints" (q, qd; columns = joints) or "base" (base_pos,
        base_rpy, base_lin_vel, base_ang_vel; columns x, y, z)."""
        if part == "joints":
            chans, names, units = JOINT_UNITS, self.joint_names, JOINT_UNITS
        elif part == "base":
            chans, names, units = BASE_UNITS, XYZ, BASE_UNITS
        else:
            raise ValueError(f"part: expected 'joints' or 'base', got {part!r}")
        if not 0 <= candidate < self.num_candidates:
            raise ValueError(f"candidate: expected an index in [0, {self.num_candidates}), got {candidate}")
        return Prediction(backend=f"newton(k={self.k})", joint_names=tuple(names),
                          measured={c: self.measured[c] for c in chans},
                          predicted={c: self.predicted[c][candidate] for c in chans},
                          splits=dict(self.splits), phases=self.phases, units=dict(units))

    def cost(self, split: str = "held", channels: Sequence[str] | None = None) -> np.ndarray:
        """(C,) sum over channels of ||Y - Yhat||^2 / ||Y - mean Y||^2 on a split (see CandidateScores)."""
        if split not in self.splits:
            raise ValueError(f"split: expected 'train' or 'held', got {split!r}")
        m = self.splits[split]
        out = np.zeros(self.num_candidates)
        for ch in channels or self.cost_channels:
            y = self.measured[ch][m]
            den = np.sum((y - y.mean(axis=0)) ** 2)
            if den == 0:
                continue
            out += np.sum((self.predicted[ch][:, m] - y[None]) ** 2, axis=(1, 2)) / den
        return out

    def scores(self) -> CandidateScores:
        return CandidateScores(list(self.candidates), self.cost("train"), self.cost("held"), self.cost_channels)

    def horizon_rms(self, channel: str = "q", candidate: int = 0) -> np.ndarray:
        """(k + 1,) RMS prediction error of a joint channel per horizon (all windows and columns)."""
        err = self.predicted[channel][candidate] - self.measured[channel]
        return np.array([np.sqrt(np.mean(err[self.horizon == h] ** 2)) if np.any(self.horizon == h) else np.nan
                         for h in range(self.k + 1)])


# ------------------------------------------------------------------------------------------ helpers
def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad, ZYX convention) of quaternions (..., 4) in x, y, z, w order."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def block_split(t: np.ndarray, valid: np.ndarray, block_s: float, holdout_fraction: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """(train, held) masks: blocks of ``block_s`` s, every round(1/holdout_fraction)-th block held out
    (the rule of the actuator replay, ``sysid.data.prepare``)."""
    period = max(2, round(1.0 / holdout_fraction))
    block = np.floor((t - t[0]) / block_s).astype(np.int64)
    held = valid & (block % period == period - 1)
    return valid & ~held, held


def prediction_channels(full_q: np.ndarray, full_qd: np.ndarray, pred_q: np.ndarray, pred_qd: np.ndarray
                        ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Measured (T, w) and predicted (C, T, w) output channels from full states."""
    rpy_m = quat_to_rpy(full_q[:, 3:7])
    rpy_m[:, 2] = np.unwrap(rpy_m[:, 2])
    rpy_p = rpy_m[None] + _wrap(quat_to_rpy(pred_q[..., 3:7]) - rpy_m[None])
    measured = {"q": full_q[:, 7:], "qd": full_qd[:, 6:], "base_pos": full_q[:, :3], "base_rpy": rpy_m,
                "base_lin_vel": full_qd[:, :3], "base_ang_vel": full_qd[:, 3:6]}
    predicted = {"q": pred_q[..., 7:], "qd": pred_qd[..., 6:], "base_pos": pred_q[..., :3], "base_rpy": rpy_p,
                 "base_lin_vel": pred_qd[..., :3], "base_ang_vel": pred_qd[..., 3:6]}
    return measured, predicted
