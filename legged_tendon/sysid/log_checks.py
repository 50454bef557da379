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


def joints_phrase(log: Log, items: list[tuple[int, float]]) -> str:
    names = [log.joint_names[j] for j, _ in items]
    if len(names) == log.num_joints > 1:
        return "every joint"
    return names[0] if len(names) == 1 else f"{len(names)} joints ({', '.join(names)})"


def span_phrase(items: list[tuple[int, float]]) -> str:
    v = [x for _, x in items]
    lo, hi = min(v), max(v)
    return f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g} to {hi:.3g}"


UNIT_FIT_R2 = 0.8  # share of a torque's variance the scaled prediction must explain before a factor is called a unit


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
    k = np.tile(params.k, L)  # gear ratio per column
    far: dict[str, list[tuple[int, float]]] = {}
    for name in ("tau_cmd", "tau_m"):  # a torque far beyond what the motors can give: another unit
        arr = raw.get(name, log.channels.get(name))
        if arr is not None:
            ratio = [(j, float(np.percentile(np.abs(arr[:, j]), 99) / peak_all[j])) for j in range(D)]
            far[name] = [(j, f) for j, f in ratio if f > 10.0]
    if far.get("tau_cmd"):  # (tau_m alone in another unit: its slope against the command says so below)
        also = " (tau_m too)" if far.get("tau_m") else ""
        out.append(f"{src}: tau_cmd{also} of {joints_phrase(log, far['tau_cmd'])} reaches {span_phrase(far['tau_cmd'])} x the "
                   "motor's peak torque (99th percentile of |value|): logged in mN*m (or A, or raw counts) instead "
                   "of N*m?")
    if "tau_m" in log:  # the applied torque follows the (clipped) command: a sign or unit slip shows as its slope
        slopes = _tau_m_slopes(log, params, raw)
        flipped = [(j, v) for j, v, _ in slopes if v < -0.5]
        scaled = [(j, v) for j, v, r2 in slopes if _unit_slip(v, r2)]
        if flipped:
            out.append(f"{src}: tau_m of {joints_phrase(log, flipped)} is {span_phrase(flipped)} x the commanded torque (about 1 "
                       f"expected): sign convention flipped for this motor? ({FLIP_FATE})")
        geared = [(j, v) for j, v in scaled if k[j] != 1.0 and abs(v - k[j]) < 0.15 * k[j]]
        # the gear ratio explains a factor only where joints of other ratios do not show it too (a unit's factor)
        geared = [(j, v) for j, v in geared
                  if not any(abs(u - v) < 0.15 * v for i, u in scaled if abs(k[i] - k[j]) > 0.15 * k[j])]
        scaled = [row for row in scaled if row not in geared]
        for j, v in geared:
            out.append(f"{src}: tau_m of {log.joint_names[j]} is {v:.3g} x the commanded torque (about 1 expected, gear "
                       f"ratio {k[j]:g}): tau_m looks like a joint-side torque?")
        if scaled:
            out.append(f"{src}: tau_m of {joints_phrase(log, scaled)} is {span_phrase(scaled)} x the commanded torque (about 1 "
                       "expected): another unit (mN*m, A of current) or scale than N*m?")
    # a constant offset between the motor encoders and A^T q: checked on the rigid columns (no tendon stretch
    # in their reading), where anything beyond the encoders' noise is a zero that was never calibrated
    rigid_cols = np.flatnonzero(np.tile(params.tendon_stage, L) == 0)
    offset = np.median(m - rigid, axis=0)
    off = [(int(j), float(offset[j])) for j in rigid_cols if abs(offset[j]) > 0.05]
    if off:
        out.append(f"{src}: m_pos of {joints_phrase(log, off)} is offset from A^T q by {span_phrase(off)} rad (median, on joints "
                   "without tendon stretch): motor-encoder zero not calibrated against the joint encoders? (the "
                   "encoder_offset effect fits it)")
    if "tau_j" in log:  # the joint torque follows A tau_m (or the clipped command A tau_cmd without tau_m)
        ratios = _tau_j_ratios(log, params, raw)
        for j, ratio, r2 in ratios if "tau_m" in log else ():
            for fac, what in ((1.0 / k[j], "tau_j looks like a motor-side torque"),
                              (k[j], "tau_m looks like a joint-side torque")):
                # a unit slip scales the whole signal: the scaled prediction must explain tau_j (a large model
                # error on a joint with a small torque, e.g. a coupled motor's cogging, also moves the factor)
                if k[j] != 1.0 and abs(ratio - fac) < 0.15 * fac and r2 >= UNIT_FIT_R2:
                    out.append(f"{src}: tau_j of {log.joint_names[j]} is {ratio:.3g} x (A tau_m) (1 expected, gear "
                               f"ratio {k[j]:g}): {what}?")
        flipped = [(j, v) for j, v, _ in ratios if v < -0.5]
        if flipped:
            against = "A tau_m" if "tau_m" in log else "A tau_cmd"
            out.append(f"{src}: tau_j of {joints_phrase(log, flipped)} is {span_phrase(flipped)} x ({against}) (about 1 expected): "
                       f"the joint-torque sensor's sign convention flipped? ({FLIP_FATE})")
    return out + dead_channel_warnings(log, src)


FLIP_FATE = ("left out of the fit; flip its sign in the logger, or with scale = -1 in a column map, to use it: "
             "docs/log_schema.md")


def _unit_slip(slope: float, r2: float) -> bool:
    """tau_m's slope on the command is a unit or scale slip: a factor no physical effect gives (the current loop
    tracks the command), or a milder gain that scales the whole signal (a current in A through a torque constant
    below 0.67 N*m/A: the scaled command explains tau_m). A mild factor below 1 is left alone: a current
    saturation or a derating gives one too."""
    return slope > 20.0 or 0.0 < slope < 0.05 or (r2 >= UNIT_FIT_R2 and slope > 1.5)


def _tau_m_slopes(log: Log, params: ActuatorParams, raw: dict[str, np.ndarray]) -> list[tuple[int, float, float]]:
    """(column, slope of tau_m on the clipped command, R^2 of tau_m on that multiple) for the motors whose two
    signals both vary; taken on the samples whose command is inside 0.9 x the peak (the unclipped ones) when
    there are >= 20."""
    peak = np.tile(params.peak_torque, log.num_joints // params.joints_per_leg)
    cmd = np.clip(raw["tau_cmd"], -peak, peak)
    tm = log["tau_m"]
    out = []
    for j in range(log.num_joints):
        inside = np.abs(raw["tau_cmd"][:, j]) < 0.9 * peak[j]
        rows = inside if inside.sum() >= 20 else np.ones(len(inside), dtype=bool)
        x, y = cmd[rows, j] - cmd[rows, j].mean(), tm[rows, j] - tm[rows, j].mean()
        if np.std(x) > 1e-3 and np.std(y) > 1e-3:
            slope = float(x @ y / (x @ x))
            out.append((j, slope, 1.0 - float(np.sum((y - slope * x) ** 2)) / float(y @ y)))
    return out


def _tau_j_pred(log: Log, params: ActuatorParams, raw: dict[str, np.ndarray]) -> tuple[np.ndarray, set[int]]:
    """(A tau_m, or A times the clipped command without tau_m, (T, D); the legs with a dead motor column). A motor
    whose tau_m runs against its command enters with its clipped command instead (a flipped motor sensor is not
    the joint sensor's slip)."""
    L = log.num_joints // params.joints_per_leg
    M = params.joints_per_leg
    peak = np.tile(params.peak_torque, L)
    cmd = np.clip(raw["tau_cmd"], -peak, peak)
    tm = cmd
    if "tau_m" in log:
        tm = log["tau_m"].copy()
        for j, v, r2 in _tau_m_slopes(log, params, raw):
            if v < -0.5 or _unit_slip(v, r2):  # its own warning: tau_j is judged against the command there
                tm[:, j] = cmd[:, j]
    pred = np.einsum("ij,tlj->tli", params.torque_map(), tm.reshape(-1, L, M)).reshape(tm.shape)
    return pred, {j // M for j in range(log.num_joints) if np.ptp(tm[:, j]) == 0.0}


def _tau_j_ratios(log: Log, params: ActuatorParams, raw: dict[str, np.ndarray]) -> list[tuple[int, float, float]]:
    """(column, least-squares factor of tau_j on its prediction (_tau_j_pred), R^2 of tau_j on that multiple) for the
    joints whose two signals both vary and whose leg has no dead motor column (no ratio to judge there)."""
    pred, dead_legs = _tau_j_pred(log, params, raw)
    tj = log["tau_j"]
    out = []
    for j in range(log.num_joints):
        x, y = pred[:, j], tj[:, j]
        if j // params.joints_per_leg not in dead_legs and np.std(x) > 1e-3 and np.std(y) > 1e-3:
            ratio = float(x @ y / (x @ x))
            r2 = 1.0 - float(np.sum((y - ratio * x) ** 2)) / float(np.sum((y - y.mean()) ** 2))
            out.append((j, ratio, r2))
    return out


def flipped_columns(log: Log, params: ActuatorParams, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Channel -> (D,) True for the torque columns whose sign convention is flipped (unit_warnings names them):
    tau_m against the command, tau_j against A tau_m (or A tau_cmd), a factor below -0.5."""
    out = {}
    for name, fn in (("tau_m", _tau_m_slopes), ("tau_j", _tau_j_ratios)):
        if name in log:
            mask = np.zeros(log.num_joints, dtype=bool)
            mask[[row[0] for row in fn(log, params, raw) if row[1] < -0.5]] = True
            out[name] = mask
    return out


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
        which = joints_phrase(log, dead)
        fate = {"tau_m": "left out of the fit", "tau_j": "left out of the fit",
                "m_pos": "its encoder error left out of the fit"}.get(name, "the replay takes it as logged")
        out.append(f"{src}: {name} of {which} holds one value ({span_phrase(dead)} {unit}) for the whole log: a dead sensor "
                   f"or a channel that was never filled? ({fate})")
    return out


def dead_columns(log: Log, name: str) -> np.ndarray:
    """(D,) True for the columns of channel ``name`` that hold one value for the whole log while its joints move
    (see dead_channel_warnings); all False when the channel is absent or nothing moves."""
    if name not in log or not _moves(log):
        return np.zeros(log.num_joints, dtype=bool)
    return np.ptp(log[name], axis=0) == 0.0


def dead_channel(log: Log, name: str) -> bool:
    """True when every column of channel ``name`` is dead (dead_columns)."""
    return name in log and bool(np.all(dead_columns(log, name)))


def _moves(log: Log) -> bool:
    return "q" in log and log.num_samples >= 3 and float(np.max(np.ptp(log["q"], axis=0))) > 0.0
