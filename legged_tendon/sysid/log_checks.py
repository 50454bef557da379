"""Plausibility checks of a log against the robot: units, signs, the transmission and dead sensors.

Each check returns sentences for the user (warnings: the log is still replayed). They catch the slips
that a real robot's logger makes and that a fit would otherwise explain with a wrong effect: an angle
in degrees, a motor whose sign convention is flipped, a torque in mN*m, a motor-side torque logged as a
joint torque, an encoder zero never calibrated, a sensor that reads one constant value.
"""

from __future__ import annotations

import numpy as np

from legged_tendon.assets.actuator_params import ActuatorParams
from legged_tendon.measurements import Log
from legged_tendon.measurements.schema import CHANNELS
from legged_tendon.kernels.transmission_ref import joint_to_motor_pos

DEG = 180.0 / np.pi


def _joints(log: Log, items: list[tuple[int, float]]) -> str:
    names = [log.joint_names[j] for j, _ in items]
    if len(names) == log.num_joints > 1:
        return "every joint"
    return names[0] if len(names) == 1 else f"{len(names)} joints ({', '.join(names)})"


def _span(items: list[tuple[int, float]]) -> str:
    v = [x for _, x in items]
    lo, hi = min(v), max(v)
    return f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g} to {hi:.3g}"


def unit_warnings(log: Log, params: ActuatorParams, raw: dict[str, np.ndarray], src: str | None = None) -> list[str]:
    """One sentence per channel whose numbers do not fit SI units, the sign conventions or the robot's
    transmission (``src`` starts each: the file, else the log's source)."""
    out = []
    src = src or str(log.meta.get("source", "log"))
    q = raw["q"]
    if np.nanmax(np.abs(q)) > 2.5 * np.pi:
        out.append(f"{src}: joint angles reach {np.nanmax(np.abs(q)):.3g} 'rad': logged in degrees? (the schema is rad)")
    D = q.shape[1]
    L = D // params.joints_per_leg
    A = params.torque_map()
    rigid = joint_to_motor_pos(q, A, L)
    m = raw["m_pos"]
    for j in range(D):
        x, y = rigid[:, j] - rigid[:, j].mean(), m[:, j] - m[:, j].mean()
        if x @ x > 0 and np.std(x) > 1e-3:
            slope = float(x @ y / (x @ x))
            if abs(slope - DEG) < 0.1 * DEG or abs(slope - 1.0 / DEG) < 0.1 / DEG:
                out.append(f"{src}: m_pos of {log.joint_names[j]} is {slope:.4g} x A^T q (1 expected): motor angle in "
                           "degrees (or radians where degrees were meant)?")
            elif abs(slope - 1.0) > 0.3 and np.std(y) > 1e-3:
                out.append(f"{src}: m_pos of {log.joint_names[j]} is {slope:.3g} x A^T q (1 expected): another gear "
                           "ratio or coupling than the parameter file's, or a motor-side encoder offset drift?")
    peak_all = np.tile(params.peak_torque, L)
    far: dict[str, list[tuple[int, float]]] = {}
    for name in ("tau_cmd", "tau_m"):  # a torque far beyond what the motors can give: another unit
        arr = raw.get(name, log.channels.get(name))
        if arr is not None:
            ratio = [(j, float(np.percentile(np.abs(arr[:, j]), 99) / peak_all[j])) for j in range(D)]
            far[name] = [(j, f) for j, f in ratio if f > 10.0]
    if far.get("tau_cmd"):  # (tau_m alone in another unit: its slope against the command says so below)
        also = " (tau_m too)" if far.get("tau_m") else ""
        out.append(f"{src}: tau_cmd{also} of {_joints(log, far['tau_cmd'])} reaches {_span(far['tau_cmd'])} x the "
                   "motor's peak torque (99th percentile of |value|): logged in mN*m (or A, or raw counts) instead "
                   "of N*m?")
    if "tau_m" in log:  # the applied torque follows the (clipped) command: a sign or unit slip shows as its slope
        peak = np.tile(params.peak_torque, L)
        cmd = np.clip(raw["tau_cmd"], -peak, peak)
        tm = log["tau_m"]
        flipped, scaled = [], []
        for j in range(D):
            inside = np.abs(raw["tau_cmd"][:, j]) < 0.9 * peak[j]  # the slope of the unclipped samples: a unit slip
            rows = inside if inside.sum() >= 20 else np.ones(len(inside), dtype=bool)  # shows as its factor
            x, y = cmd[rows, j] - cmd[rows, j].mean(), tm[rows, j] - tm[rows, j].mean()
            if np.std(x) > 1e-3 and np.std(y) > 1e-3:
                slope = float(x @ y / (x @ x))
                if slope < -0.5:
                    flipped.append((j, slope))
                elif slope > 20.0 or 0.0 < slope < 0.05:
                    scaled.append((j, slope))
        if flipped:
            out.append(f"{src}: tau_m of {_joints(log, flipped)} is {_span(flipped)} x the commanded torque (about 1 "
                       "expected): sign convention flipped for this motor?")
        if scaled:
            out.append(f"{src}: tau_m of {_joints(log, scaled)} is {_span(scaled)} x the commanded torque (about 1 "
                       "expected): another unit (mN*m, A of current) or scale than N*m?")
    # a constant offset between the motor encoders and A^T q: checked on the rigid columns (no tendon stretch
    # in their reading), where anything beyond the encoders' noise is a zero that was never calibrated
    rigid_cols = np.flatnonzero(np.tile(params.tendon_stage, L) == 0)
    offset = np.median(m - rigid, axis=0)
    off = [(int(j), float(offset[j])) for j in rigid_cols if abs(offset[j]) > 0.05]
    if off:
        out.append(f"{src}: m_pos of {_joints(log, off)} is offset from A^T q by {_span(off)} rad (median, on joints "
                   "without tendon stretch): motor-encoder zero not calibrated against the joint encoders? (the "
                   "encoder_offset effect fits it)")
    if "tau_j" in log:  # the joint torque follows A tau_m (or the clipped command A tau_cmd without tau_m)
        tm = log["tau_m"] if "tau_m" in log else np.clip(raw["tau_cmd"], -np.tile(params.peak_torque, L),
                                                         np.tile(params.peak_torque, L))
        tj = log["tau_j"]
        pred = np.einsum("ij,tlj->tli", A, tm.reshape(-1, L, params.joints_per_leg)).reshape(tm.shape)
        k = np.tile(params.k, L)
        against = "A tau_m" if "tau_m" in log else "A tau_cmd"
        flipped = []
        M = params.joints_per_leg
        dead_legs = {j // M for j in range(D) if np.ptp(tm[:, j]) == 0.0}  # a dead motor column: no ratio to judge
        for j in range(D):
            x, y = pred[:, j], tj[:, j]
            if j // M not in dead_legs and np.std(x) > 1e-3 and np.std(y) > 1e-3:
                ratio = float(x @ y / (x @ x))
                if ratio < -0.5:
                    flipped.append((j, ratio))
                if "tau_m" not in log:
                    continue
                for fac, what in ((1.0 / k[j], "tau_j looks like a motor-side torque"),
                                  (k[j], "tau_m looks like a joint-side torque")):
                    if k[j] != 1.0 and abs(ratio - fac) < 0.15 * fac:
                        out.append(f"{src}: tau_j of {log.joint_names[j]} is {ratio:.3g} x (A tau_m) (1 expected, gear "
                                   f"ratio {k[j]:g}): {what}?")
        if flipped:
            out.append(f"{src}: tau_j of {_joints(log, flipped)} is {_span(flipped)} x ({against}) (about 1 expected): "
                       "the joint-torque sensor's sign convention flipped?")
    return out + dead_channel_warnings(log, src)


DEAD_CHANNELS = ("q", "m_pos", "tau_m", "tau_j", "tau_cmd")


def dead_channel_warnings(log: Log, src: str) -> list[str]:
    """One sentence per channel with columns that hold one value for the whole log while the log's joints
    move (a dead sensor, an unconnected field, a torque channel that was never filled)."""
    if not _moves(log):
        return []  # nothing moves: a constant reading is then no sign of a dead sensor
    out = []
    for name in DEAD_CHANNELS:
        if name not in log:
            continue
        arr = log[name]
        dead = [(j, float(arr[0, j])) for j in range(arr.shape[1]) if np.ptp(arr[:, j]) == 0.0]
        if not dead:
            continue
        unit = CHANNELS[name].unit
        which = _joints(log, dead)
        fate = ("left out of the fit" if len(dead) == arr.shape[1] and name in ("tau_m", "tau_j")
                else "the fit compares it as measured")
        out.append(f"{src}: {name} of {which} holds one value ({_span(dead)} {unit}) for the whole log: a dead sensor "
                   f"or a channel that was never filled? ({fate})")
    return out


def dead_channel(log: Log, name: str) -> bool:
    """True when every column of channel ``name`` holds one value for the whole log while its joints move (see
    dead_channel_warnings)."""
    return name in log and _moves(log) and bool(np.all(np.ptp(log[name], axis=0) == 0.0))


def _moves(log: Log) -> bool:
    return "q" in log and log.num_samples >= 3 and float(np.max(np.ptp(log["q"], axis=0))) > 0.0
