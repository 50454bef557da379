"""Jump and actuator metrics of a recorded rollout (paper Sec. 3 evaluation quantities).

Per env the recording is cut at episode ends; flights are runs of >= ``min_flight_s`` with no foot in
contact. Heights are base heights (the base carries 75 % of the mass; the COM apex follows it).
"""

from __future__ import annotations

import numpy as np

from legged_tendon.envs.base.math_utils import quat_to_roll_pitch
from legged_tendon.rl.rollout import Rollout


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index pairs of the True runs of a 1-D bool array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _roll_pitch(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import torch

    q = torch.as_tensor(quat.reshape(-1, 4))
    r, p = quat_to_roll_pitch(q)
    return r.numpy().reshape(quat.shape[:-1]), p.numpy().reshape(quat.shape[:-1])


def jump_metrics(ro: Rollout, min_flight_s: float = 0.04, upright_window_s: float = 0.5,
                 upright_tilt: float = 0.5, warmup_s: float = 0.5) -> dict[str, float]:
    """Metrics averaged over envs (mean and std across envs, ``<name>`` and ``<name>_std``)."""
    c = ro.channels
    T, N = ro.done.shape
    dt = ro.dt
    roll, pitch = _roll_pitch(c["base_quat"])
    z = c["base_pos"][..., 2]
    airborne = c["contact"].sum(-1) == 0
    win = int(round(upright_window_s / dt))
    warm = int(round(warmup_s / dt))
    per_env: dict[str, list[float]] = {k: [] for k in ("apex_gain", "flight_time", "jumps_per_s", "foot_clearance")}
    landings = successes = 0
    for e in range(N):
        ends = np.flatnonzero(ro.done[:, e])
        starts = np.concatenate([[0], ends + 1])
        stops = np.concatenate([ends + 1, [T]])
        apex, flight, clear, njumps, dur = [], [], [], 0, 0.0
        for s0, s1 in zip(starts, stops):
            s0 = s0 + warm
            if s1 - s0 < 2:
                continue
            dur += (s1 - s0) * dt
            seg_air = airborne[s0:s1, e]
            seg_term = ro.terminated[s0:s1, e]
            for a, b in _runs(seg_air):
                if (b - a) * dt < min_flight_s or a == 0:
                    continue
                njumps += 1
                apex.append(z[s0 + a:s0 + b, e].max() - ro.stand_height)
                flight.append((b - a) * dt)
                fz = c["x_foot_z"][s0 + a:s0 + b, e]
                clear.append(float(fz.max(0).min()))
                if b + win <= s1 - s0:  # landing with a full window left in this episode
                    landings += 1
                    w = slice(s0 + b, s0 + b + win)
                    ok = not seg_term[b:b + win].any() and np.all(np.abs(roll[w, e]) < upright_tilt) and \
                        np.all(np.abs(pitch[w, e]) < upright_tilt)
                    successes += int(ok)
                elif b < s1 - s0 and seg_term[b:].any():  # fell before a full window elapsed
                    landings += 1
        per_env["apex_gain"].append(float(np.mean(apex)) if apex else 0.0)
        per_env["flight_time"].append(float(np.mean(flight)) if flight else 0.0)
        per_env["foot_clearance"].append(float(np.mean(clear)) if clear else 0.0)
        per_env["jumps_per_s"].append(njumps / dur if dur > 0 else 0.0)
    valid = ~ro.done  # drop the reset samples
    tau_j = c.get("x_tau_j_applied", c["tau_j"])  # the applied torque (a sensor effect changes only the reading)
    # the bounds are intervals [lo, hi]; a recording without the lower ends has symmetric ones (lo = -hi)
    safe_hi = c["tau_j_safe"]
    safe_lo = c.get("tau_j_safe_lo", -safe_hi)
    over_all = (tau_j > safe_hi + 1e-6) | (tau_j < safe_lo - 1e-6)
    over = over_all[valid]
    power = np.abs(tau_j * c["qd"])
    qd = c["qd"]
    jitter = np.sqrt(np.mean((qd[2:] - 2 * qd[1:-1] + qd[:-2]) ** 2, axis=(0, 2)))
    m_hi = c["tau_m_bound"]
    m_lo = c.get("tau_m_bound_lo", -m_hi)
    overshoot = np.maximum(np.maximum(c["tau_cmd"] - m_hi, m_lo - c["tau_cmd"]), 0.0)  # distance outside [lo, hi]
    out: dict[str, float] = {}
    for k, v in per_env.items():
        out[k], out[f"{k}_std"] = float(np.mean(v)), float(np.std(v))
    env_metrics = {
        "peak_joint_power": power.max(axis=(0, 2)),
        "roll_rms": np.sqrt(np.mean(roll**2, axis=0)),
        "pitch_rms": np.sqrt(np.mean(pitch**2, axis=0)),
        "dof_vel_jitter": jitter,
        "torque_overshoot": overshoot.mean(axis=(0, 2)),
        "over_bound_share": over_all.mean(axis=(0, 2)),
    }
    for k, v in env_metrics.items():
        out[k], out[f"{k}_std"] = float(np.mean(v)), float(np.std(v))
    out["over_bound_share_all"] = float(over.mean()) if over.size else 0.0
    out["landings"] = float(landings)
    out["landing_success"] = successes / landings if landings else 0.0
    out["falls"] = float(ro.terminated.sum())
    return out


METRIC_LABELS = {
    "apex_gain": ("apex base-height gain over standing", "m"),
    "flight_time": ("flight time per jump", "s"),
    "jumps_per_s": ("jumps per second", "1/s"),
    "foot_clearance": ("foot clearance (lower foot, max in flight)", "m"),
    "landing_success": ("landings upright for 0.5 s", "share"),
    "over_bound_share": ("torque samples outside the safe bound", "share"),
    "peak_joint_power": ("peak instantaneous joint power", "W"),
    "roll_rms": ("roll RMS", "rad"),
    "pitch_rms": ("pitch RMS", "rad"),
    "dof_vel_jitter": ("joint-velocity jitter (2nd difference RMS)", "rad/s"),
    "torque_overshoot": ("mean command outside the motor bound", "N*m"),
    "falls": ("falls (terminations)", "count"),
}


def format_metrics(m: dict[str, float]) -> str:
    """A plain-text table of the metrics."""
    rows = [f"{'metric':<45} {'value':>12} {'std':>10}  unit"]
    for k, (label, unit) in METRIC_LABELS.items():
        std = m.get(f"{k}_std")
        rows.append(f"{label:<45} {m[k]:>12.4g} {'' if std is None else f'{std:.3g}':>10}  {unit}")
    return "\n".join(rows)
