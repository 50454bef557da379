"""The measurement log schema: channel table, metadata conventions and the one error type.

A log is a set of per-sample channels on one time base, in SI units, plus a JSON-serialisable
metadata dict. The same schema is written by ``play.py`` (simulated rollouts), by the hidden-effect
generator and by converters of hardware logs, so any two logs can be compared with one command.
``docs/log_schema.md`` is the human-readable version of this file.

Widths: ``None`` = a 1-D channel (only ``time``); an int = a fixed number of columns; ``"D"`` = one
column per joint, ``D = len(meta["joint_names"])`` (10 for the tendon biped, left leg then right, each
hip_pitch, hip_roll, hip_yaw, knee_pitch, ankle_pitch). Channels whose name starts with ``x_`` are user
extras of any width; any other name outside :data:`CHANNELS` is an error.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Literal

from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES

SCHEMA_VERSION = 1
EXTRA_PREFIX = "x_"
# extra channels with a meaning the workbench knows
REPLAY_INVALID = "x_replay_invalid"  # 1 where a sample must not be compared (a reset inside a rollout)
CTRL_Q, CTRL_QD = "x_q_ctrl", "x_qd_ctrl"  # the joint state the controller read (a simulated rollout)
META_KEY = "legged_tendon_meta"  # Parquet schema-metadata key / MCAP metadata-record name
SIDECAR_SUFFIX = ".meta.json"  # CSV (and MCAP) metadata sidecar: "<file>.meta.json"

# Joint order of the tendon biped: left leg then right, each in the robot's joint order (Newton DOF order).
LEG_JOINTS = JOINT_NAMES
BIPED_JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEG_NAMES for j in LEG_JOINTS)

DEFAULT_CONVENTIONS: dict[str, str] = {
    "quaternion": "xyzw",
    "frames": "world z-up, base velocities in world frame",
    "joint_signs": "positive knee = flexion",
    "motor_side": "theta_m = A^T q",
}

# Plausibility limits (see validate.py): a joint angle beyond 2*pi or a speed beyond 200 rad/s is
# almost certainly a unit mistake (degrees for radians), not a measurement.
MAX_ABS_ANGLE = 2.0 * math.pi  # rad
MAX_ABS_RATE = 200.0  # rad/s
QUAT_NORM_TOL = 1e-2


class LogError(ValueError):
    """A malformed log, file or metadata. The message is one line naming file, channel and problem."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


@dataclass(frozen=True)
class ChannelSpec:
    """One channel of the schema.

    Attributes:
        width: ``None`` (1-D, only ``time``), a fixed column count, or ``"D"`` (one per joint).
        unit: SI unit string as written in ``meta["units"]`` (``"1"`` = dimensionless).
        description: what the channel holds, including frame and side (joint/motor).
        required: whether every log must carry it (only ``time``); callers add their own needs via
            ``required=[...]``.
        components: column suffixes for fixed widths (CSV/Parquet ``"<channel>.<component>"``);
            ``None`` for ``"D"`` channels, whose components are the joint names.
        max_abs: plausibility bound on ``|value|`` in ``unit`` (``None``: not checked).
    """

    width: int | Literal["D"] | None
    unit: str
    description: str
    required: bool = False
    components: tuple[str, ...] | None = None
    max_abs: float | None = None


_XYZ = ("x", "y", "z")
_LR = ("left", "right")

CHANNELS: dict[str, ChannelSpec] = {
    "time": ChannelSpec(None, "s", "sample time, strictly increasing", required=True),
    "q": ChannelSpec("D", "rad", "joint position (joint side)", max_abs=MAX_ABS_ANGLE),
    "qd": ChannelSpec("D", "rad/s", "joint velocity (joint side)", max_abs=MAX_ABS_RATE),
    "m_pos": ChannelSpec("D", "rad", "motor position, motor side (theta_m = A^T q)"),
    "m_vel": ChannelSpec("D", "rad/s", "motor velocity, motor side"),
    "m_target": ChannelSpec("D", "rad", "motor position target, motor side"),
    "q_target": ChannelSpec("D", "rad", "joint position target (joint side)", max_abs=MAX_ABS_ANGLE),
    "tau_cmd": ChannelSpec("D", "N*m", "commanded motor torque before clipping, motor side"),
    "tau_m": ChannelSpec("D", "N*m", "applied motor torque (after clipping), motor side"),
    "tau_j": ChannelSpec("D", "N*m", "applied joint torque (joint side)"),
    "tau_j_safe": ChannelSpec("D", "N*m", "dynamic safe joint-torque bound (joint side; the upper end of the safe "
                              "interval)"),
    "tau_j_safe_lo": ChannelSpec("D", "N*m", "lower end of the safe joint-torque interval (signed, joint side); "
                                 "optional: a log without it has a symmetric bound, lower end -tau_j_safe"),
    "tau_m_bound": ChannelSpec("D", "N*m", "motor-space clip bound of the motor torque (the upper end of the clip "
                               "interval)"),
    "tau_m_bound_lo": ChannelSpec("D", "N*m", "lower end of the motor-space clip interval (signed); optional: a log "
                                  "without it has a symmetric bound, lower end -tau_m_bound"),
    "actions": ChannelSpec("D", "1", "policy output (before scaling)"),
    "base_pos": ChannelSpec(3, "m", "base position in the world frame", components=_XYZ),
    "base_quat": ChannelSpec(4, "1", "base orientation quaternion x, y, z, w (unit norm), world frame",
                             components=("x", "y", "z", "w")),
    "base_lin_vel": ChannelSpec(3, "m/s", "base linear velocity in the world frame", components=_XYZ),
    "base_ang_vel": ChannelSpec(3, "rad/s", "base angular velocity in the world frame", components=_XYZ,
                                max_abs=MAX_ABS_RATE),
    "foot_force": ChannelSpec(2, "N", "foot normal contact force, left and right", components=_LR),
    "contact": ChannelSpec(2, "0/1", "foot contact flag, left and right (0 or 1)", components=_LR),
}

# Keys of meta: the required ones and the optional ones with their expected Python types.
REQUIRED_META = ("robot", "rate_hz", "joint_names")
OPTIONAL_META_TYPES: dict[str, type | tuple[type, ...]] = {
    "schema_version": int,
    "source": str,
    "conventions": dict,
    "units": dict,
    "task": str,
    "policy": str,
    "env_index": int,
    "notes": str,
    "hidden_effect": dict,
    "controller": dict,
}


def is_extra(name: str) -> bool:
    """True for user-extra channel names (``x_...``)."""
    return name.startswith(EXTRA_PREFIX) and len(name) > len(EXTRA_PREFIX)


def expected_width(name: str, num_joints: int) -> int | None:
    """Column count of a schema channel (``None`` for the 1-D ``time``); LogError for unknown names."""
    spec = CHANNELS.get(name)
    if spec is None:
        raise LogError(f"unknown channel {name!r} (not in the schema; user extras must start with 'x_')")
    if spec.width == "D":
        return num_joints
    return spec.width


def component_names(name: str, width: int, joint_names: list[str] | tuple[str, ...]) -> list[str]:
    """Column suffixes of a channel: joint names for ``"D"`` channels, the spec's components for fixed
    widths, ``"0".."width-1"`` for extras."""
    spec = CHANNELS.get(name)
    if spec is not None and spec.width == "D":
        return list(joint_names)
    if spec is not None and spec.components is not None:
        return list(spec.components)
    return [str(i) for i in range(width)]


def make_meta(robot: str, rate_hz: float, joint_names: list[str] | tuple[str, ...] = BIPED_JOINT_NAMES,
              source: str = "play", **optional: Any) -> dict[str, Any]:
    """A complete metadata dict: schema version, default conventions and the given fields.

    Args:
        robot: robot name, e.g. ``"tendon_biped"``.
        rate_hz: nominal sample rate, Hz.
        joint_names: the D joint names in column order.
        source: ``"play"``, ``"generator"``, ``"hardware"`` or another producer name.
        **optional: any of task, policy, env_index, notes, hidden_effect, conventions, units, ...
    """
    meta: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "robot": str(robot),
        "rate_hz": float(rate_hz),
        "joint_names": [str(n) for n in joint_names],
        "source": str(source),
        "conventions": dict(DEFAULT_CONVENTIONS),
    }
    conventions = optional.pop("conventions", None)
    if conventions is not None:
        meta["conventions"].update(conventions)
    meta.update(optional)
    return meta


def complete_meta(meta: dict[str, Any], channel_names: list[str]) -> dict[str, Any]:
    """A copy of ``meta`` with schema_version, conventions and units filled in (what writers store).

    Existing entries are kept; ``units`` gets the schema unit of every known channel present and the
    given unit (or ``""``) of every extra.
    """
    out = json.loads(dumps_meta(meta))
    out.setdefault("schema_version", SCHEMA_VERSION)
    conv = dict(DEFAULT_CONVENTIONS)
    conv.update(out.get("conventions") or {})
    out["conventions"] = conv
    given = out.get("units") or {}
    out["units"] = {n: (CHANNELS[n].unit if n in CHANNELS else str(given.get(n, ""))) for n in channel_names}
    return out


def _json_default(obj: Any) -> Any:
    """JSON encoder fallback for NumPy scalars and arrays in metadata."""
    tolist = getattr(obj, "tolist", None)
    if callable(tolist):
        return tolist()
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def dumps_meta(meta: dict[str, Any], indent: int | None = None) -> str:
    """Metadata as JSON with sorted keys (NumPy scalars/arrays converted); LogError if not serialisable."""
    try:
        return json.dumps(meta, default=_json_default, allow_nan=False, sort_keys=True, indent=indent)
    except (TypeError, ValueError) as exc:
        raise LogError(f"metadata is not JSON-serialisable: {exc}") from None


def loads_meta(text: str | bytes, source: str) -> dict[str, Any]:
    """Parse stored metadata JSON; LogError naming ``source`` if it is not a JSON object."""
    try:
        meta = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise LogError(f"{source}: metadata is not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise LogError(f"{source}: metadata must be a JSON object, got {type(meta).__name__}")
    return meta
