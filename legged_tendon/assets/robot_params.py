"""Robot geometry parameter file (``robot.toml``): loading and validation. Units: m, kg, rad."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from legged_tendon import ROBOTS_DIR

JOINT_NAMES = ("hip_pitch", "hip_roll", "hip_yaw", "knee_pitch", "ankle_pitch")
LEG_NAMES = ("left", "right")
MIRRORED = ("hip_roll", "hip_yaw")  # sign flips on the right leg

_FIELDS: dict[str, tuple[str, ...]] = {
    "torso": ("size", "center_z", "mass", "head_radius", "head_mass", "arm_mass", "arm_length", "arm_radius"),
    "leg": ("hip_offset_y", "hip_offset_z", "hip_link_mass", "hip_roll_link_mass", "thigh_length", "thigh_radius",
            "thigh_mass", "shank_length", "shank_radius", "shank_mass", "foot_size", "foot_offset_x", "foot_drop",
            "foot_mass"),
    "joints": JOINT_NAMES + ("damping", "armature", "friction"),
    "default_pose": JOINT_NAMES,
    "contact": ("friction",),
}


class RobotParamsError(ValueError):
    """A malformed robot parameter file."""


@dataclass(frozen=True)
class RobotParams:
    """Validated robot geometry; sections are read-only dicts of the TOML file."""

    name: str
    torso: dict[str, Any]
    leg: dict[str, Any]
    joints: dict[str, Any]
    default_pose: dict[str, float]
    contact: dict[str, float]
    path: Path

    @property
    def total_mass(self) -> float:
        """Total mass in kg."""
        t, lg = self.torso, self.leg
        per_leg = lg["hip_link_mass"] + lg["hip_roll_link_mass"] + lg["thigh_mass"] + lg["shank_mass"] + lg["foot_mass"]
        return t["mass"] + t["head_mass"] + 2 * t["arm_mass"] + 2 * per_leg

    def joint_range(self, leg: str, joint: str) -> tuple[float, float]:
        """(lower, upper) in rad, mirrored for the right leg where needed."""
        lo, hi = self.joints[joint]
        if leg == "right" and joint in MIRRORED:
            return -hi, -lo
        return lo, hi

    def default_angle(self, leg: str, joint: str) -> float:
        """Default (crouched stance) joint angle, rad."""
        v = float(self.default_pose[joint])
        return -v if leg == "right" and joint in MIRRORED else v


def robot_dir(name: str = "tendon_biped") -> Path:
    """Folder of a robot's resources."""
    return ROBOTS_DIR / name


def load_robot_params(path: str | Path | None = None) -> RobotParams:
    """Read and validate ``robot.toml`` (default: the tendon biped's)."""
    path = Path(path) if path else robot_dir() / "robot.toml"
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise RobotParamsError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise RobotParamsError(f"{path}: not valid TOML ({exc})") from None
    for key in doc:
        if key not in _FIELDS and key != "name":
            raise RobotParamsError(f"{path}: unknown section {key!r}")
    secs: dict[str, dict[str, Any]] = {}
    for sec, fields in _FIELDS.items():
        if sec not in doc:
            raise RobotParamsError(f"{path}: missing section [{sec}]")
        unknown = set(doc[sec]) - set(fields)
        if unknown:
            raise RobotParamsError(f"{path}: unknown keys in [{sec}]: {sorted(unknown)}")
        missing = [f for f in fields if f not in doc[sec]]
        if missing:
            raise RobotParamsError(f"{path}: missing keys in [{sec}]: {missing}")
        secs[sec] = dict(doc[sec])
    for j in JOINT_NAMES:
        lo, hi = secs["joints"][j]
        if not lo < hi:
            raise RobotParamsError(f"{path}: joints.{j} range must have lower < upper, got {[lo, hi]}")
        if max(abs(lo), abs(hi)) > 3.2:
            raise RobotParamsError(f"{path}: joints.{j} range {[lo, hi]} exceeds pi: degrees given instead of rad?")
        if not lo <= secs["default_pose"][j] <= hi:
            raise RobotParamsError(f"{path}: default_pose.{j} = {secs['default_pose'][j]} outside its range {[lo, hi]}")
    for sec in ("torso", "leg"):
        for key, val in secs[sec].items():
            vals = val if isinstance(val, list) else [val]
            if key.endswith(("mass", "length", "radius", "size")) and any(v <= 0 for v in vals):
                raise RobotParamsError(f"{path}: {sec}.{key} must be > 0, got {val}")
    return RobotParams(name=str(doc.get("name", path.parent.name)), path=path, **secs)
