"""What the actuator replay needs of a log, and logs that measure only one side of the transmission.

A log must hold the commanded motor torque ``tau_cmd`` (the replay's input; or the targets and PD gains of a
position-controlled driver, ``sysid.pd_command``) and the joint angles ``q`` or the motor angles ``m_pos``
(:func:`require_logged`; a measured torque is checked by ``sysid.data.prepare``).

The actuator-domain replay needs the joint state (q, qd: the inputs of the chain and of the effects) and the
motor angles (m_pos: the controller's clip bound and the encoder-error channel enc_err = m_pos - A^T q).
Many tendon-driven robots log only their motor encoders (the joint angle is estimated from them), and some
test stands only joint encoders. :func:`complete_sides` fills the missing side through the rigid
transmission of the parameter file (theta_m = A^T q, ``kernels.transmission_ref``) and says so:

* only ``m_pos``: q = A^-T m_pos (rad) and, from ``m_vel`` where logged, qd = A^-T m_vel (rad/s);
* only ``q``: m_pos = A^T q (rad);
* no ``qd`` (after the above): qd = dq/dt by central differences (rad/s); the offline state estimate, the
  default for a measured log, re-derives it from q anyway.

With one side derived, enc_err is zero by construction: effects that show only in the encoder error (tendon
stretch, backlash, a coupling error) cannot be told from this log, and the replay leaves the channel out. A q
taken from the motor encoders of compliant tendons is off by the stretch (the joint moves less than the motors).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from legged_tendon.kernels.transmission_ref import joint_to_motor_pos, motor_to_joint_pos
from legged_tendon.measurements import Log, LogError, validate_log
from legged_tendon.sysid.pd_command import pd_spec

LOGGED = ("tau_cmd",)  # what a log must hold, besides q or m_pos
SIDES = ("q", "m_pos")
TARGETS = ("q_target", "m_target")


def require_logged(log: Log, src: str) -> Mapping[str, Any] | None:
    """Raise LogError (one line) when the log lacks tau_cmd (and names no PD controller to compute it from,
    ``sysid.pd_command``), or both q and m_pos; validate the schema. Returns the checked PD controller that
    tau_cmd is to be computed from (``pd_command.pd_spec``), or None."""
    pd = pd_spec(log, src)
    if pd is None and "tau_cmd" not in log and any(c in log for c in TARGETS):
        raise LogError(f"{src}: the actuator replay needs the commanded motor torque 'tau_cmd' (before the "
                       f"controller's clip); the log has position targets ({', '.join(c for c in TARGETS if c in log)}) "
                       "only: log the torque the position loop commands, give the driver's PD gains in the metadata "
                       "(controller = {space, kp, kd}, docs/log_schema.md), or replay the whole robot in P mode "
                       "(compare --backend newton)")
    validate_log(log, required=list(LOGGED) if pd is None else [], source=src)
    require_one_side(log, src)
    return pd


def require_one_side(log: Log, src: str) -> None:
    """Raise LogError when the log has neither the joint angles q nor the motor angles m_pos."""
    if not any(c in log for c in SIDES):
        raise LogError(f"{src}: the replay needs the joint angles 'q' or the motor angles 'm_pos' (neither is in "
                       f"the log; log has: {', '.join(log.channels)})")


def complete_sides(log: Log, A: np.ndarray, num_legs: int, src: str) -> tuple[Log, tuple[str, ...], frozenset[str]]:
    """Fill q / qd / m_pos that the log lacks from the other side of the rigid transmission.

    Args:
        log: the measurement log, joints in the robot's order.
        A: (M, M) or (L, M, M) torque map of the parameter file (tau_j = A tau_m).
        num_legs: L.
        src: the log's name for messages.

    Returns:
        (log with the filled channels, one warning line per filled channel, names of the filled channels).

    Raises:
        LogError: neither q nor m_pos is in the log.
    """
    require_one_side(log, src)
    fill: dict[str, np.ndarray] = {}
    notes: list[str] = []
    if "q" not in log:
        fill["q"] = motor_to_joint_pos(log["m_pos"], A, num_legs)
        how = "q = A^-T m_pos"
        if "qd" not in log and "m_vel" in log:
            fill["qd"] = motor_to_joint_pos(log["m_vel"], A, num_legs)
            how += ", qd = A^-T m_vel"
        notes.append(f"{src}: no joint angles (q): taken from the motor encoders through the rigid transmission "
                     f"({how}), so q carries any tendon stretch; the encoder error enc_err is not compared "
                     "(tendon stretch, backlash and coupling errors cannot be told from this log)")
    elif "m_pos" not in log:
        fill["m_pos"] = joint_to_motor_pos(log["q"], A, num_legs)
        notes.append(f"{src}: no motor angles (m_pos): taken from the joint encoders through the rigid "
                     "transmission (m_pos = A^T q); the encoder error enc_err is not compared (tendon stretch, "
                     "backlash and coupling errors cannot be told from this log)")
    if "qd" not in log and "qd" not in fill:
        q = fill.get("q", log["q"] if "q" in log else None)
        fill["qd"] = np.gradient(q, log.time, axis=0) if log.num_samples >= 2 else np.zeros_like(q)
        notes.append(f"{src}: no joint velocity (qd): differentiated from q (central differences)")
    if not fill:
        return log, (), frozenset()
    return log.with_channels(fill), tuple(notes), frozenset(fill)


ORIGIN = {"q": "A^-T m_pos", "qd": "from the motor velocities or dq/dt", "m_pos": "A^T q"}


def derived_origin(message: str, derived: frozenset[str]) -> str:
    """A validation message about a filled channel, with where its values came from (the log does not hold it)."""
    for name in sorted(derived):
        message = message.replace(f"channel '{name}'", f"channel '{name}' (not logged: {ORIGIN[name]})", 1)
    return message
