"""The commanded motor torque of a position-controlled robot, from its logged targets and the driver's PD gains.

Many drivers close a position loop themselves (the robot sends a target angle, the driver computes the torque)
and the logger writes the target, not the torque. The actuator replay's input is that torque, so a log without
``tau_cmd`` whose metadata names the driver's controller gets it computed here:

    meta["controller"] = {"type": "pd", "space": "motor", "kp": 40.0, "kd": [1.0, ...]}

* ``space = "motor"``: tau_cmd = kp (m_target - m_pos) - kd m_vel (N*m), per motor;
* ``space = "joint"``: tau_j = kp (q_target - q) - kd qd per joint, tau_cmd = A^-1 tau_j (the motor torques
  that give it through the rigid transmission);

kp in N*m/rad and kd in N*m*s/rad, one number for every joint or one per joint in the log's column order
(``joint_names``). The derivative acts on the measured velocity (target velocity 0), as most position-mode
drivers do. The driver runs its loop faster than the log and on its own encoder samples, so the computed
command is the log-rate view of it (said in a warning). A log that has ``tau_cmd`` is never changed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from legged_tendon.kernels.transmission_ref import joint_to_motor_torque
from legged_tendon.measurements import Log, LogError

SPACES = {"motor": ("m_target", "m_pos", "m_vel"), "joint": ("q_target", "q", "qd")}
GAINS = ("x_pd_kp", "x_pd_kd")  # the gains as constant per-joint columns (they follow the columns' reordering)
KEYS = {"type", "space", "kp", "kd"}


def pd_spec(log: Log, src: str) -> Mapping[str, Any] | None:
    """The log's PD controller description (checked), or None when the log has tau_cmd or names no controller.

    Raises:
        LogError: a malformed ``controller`` entry (unknown key or type, space, gains that are not finite and
            >= 0 or not one per joint).
    """
    ctl = log.meta.get("controller")
    if "tau_cmd" in log or ctl is None:
        return None
    where = f"{src}: metadata controller"
    if not isinstance(ctl, Mapping):
        raise LogError(f"{where} must be a table {{type, space, kp, kd}}, got {type(ctl).__name__}")
    unknown = sorted(set(ctl) - KEYS)
    if unknown:
        raise LogError(f"{where}: unknown key(s) {unknown} (known: {', '.join(sorted(KEYS))})")
    if ctl.get("type", "pd") != "pd":
        raise LogError(f"{where}.type: only 'pd' is known, got {ctl.get('type')!r}")
    if ctl.get("space") not in SPACES:
        raise LogError(f"{where}.space: expected 'motor' or 'joint', got {ctl.get('space')!r}")
    D = log.num_joints
    for key in ("kp", "kd"):
        if key not in ctl:
            raise LogError(f"{where}.{key} is missing (N*m/rad for kp, N*m*s/rad for kd)")
        try:
            g = np.asarray(ctl[key], dtype=float)
        except (TypeError, ValueError):
            raise LogError(f"{where}.{key}: expected a number or a list of {D} numbers, got {ctl[key]!r}") from None
        if g.ndim > 1 or (g.ndim == 1 and g.size != D):
            raise LogError(f"{where}.{key}: expected one number or {D} (one per joint), got {g.size}")
        if not np.all(np.isfinite(g)) or np.any(g < 0):
            raise LogError(f"{where}.{key}: gains must be finite and >= 0, got {ctl[key]!r}")
    target = SPACES[ctl["space"]][0]
    if target not in log:
        raise LogError(f"{where}: a {ctl['space']}-space PD needs the target channel {target!r} (log has: "
                       f"{', '.join(log.channels)})")
    return ctl


def attach_gains(log: Log, ctl: Mapping[str, Any]) -> Log:
    """The log with the gains as constant per-joint extra columns (so they follow a reordering of the joints)."""
    T, D = log.num_samples, log.num_joints
    return log.with_channels({name: np.broadcast_to(np.asarray(ctl[key], dtype=float), (T, D)).copy()
                              for name, key in zip(GAINS, ("kp", "kd"))})


def pd_command(log: Log, ctl: Mapping[str, Any], A: np.ndarray, num_legs: int, src: str) -> tuple[Log, str]:
    """(log with tau_cmd computed from the targets, without the gain columns; the warning line).

    Args:
        log: joints in the robot's order, both sides of the transmission present (``sysid.one_side``), gains
            attached by :func:`attach_gains`.
        ctl: the checked controller description (:func:`pd_spec`).
        A: (M, M) or (L, M, M) torque map (tau_j = A tau_m).
        num_legs: L.
        src: the log's name for messages.
    """
    target, pos, vel = SPACES[ctl["space"]]
    kp, kd = log[GAINS[0]], log[GAINS[1]]
    if vel in log:
        rate = log[vel]
    else:
        rate = np.gradient(log[pos], log.time, axis=0)
    tau = kp * (log[target] - log[pos]) - kd * rate
    if ctl["space"] == "joint":
        tau = joint_to_motor_torque(tau, A, num_legs)
    chans = {k: v for k, v in log.channels.items() if k not in GAINS}
    chans["tau_cmd"] = tau
    note = (f"{src}: no tau_cmd: computed from the {ctl['space']}-space PD of the metadata (tau = kp ({target} - "
            f"{pos}) - kd {vel if vel in log else 'd' + pos + '/dt'}"
            + (", tau_cmd = A^-1 tau" if ctl["space"] == "joint" else "")
            + ") at the log's rate; a driver that runs its loop faster sees other samples")
    return Log(chans, log.meta), note
