"""Generate the biped's MJCF from ``robot.toml`` (explicit inertials so Newton and MuJoCo agree).

Bodies per leg: hip_pitch_link -> hip_roll_link -> thigh (after hip_yaw) -> shank (after knee)
-> foot (after ankle). Frames: x forward, y left, z up; knee flexion is positive pitch, hip
flexion negative pitch, positive ankle pitch lowers the toe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES, RobotParams

AXES = {"hip_pitch": "0 1 0", "hip_roll": "1 0 0", "hip_yaw": "0 0 1", "knee_pitch": "0 1 0", "ankle_pitch": "0 1 0"}
FLOOR_NAME = "floor"


@dataclass
class Inertial:
    """Mass (kg), centre of mass (m, body frame) and inertia tensor about the COM (kg*m^2)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @staticmethod
    def box(mass: float, size: list[float], pos: list[float]) -> "Inertial":
        x, y, z = size
        d = mass / 12.0 * np.array([y * y + z * z, x * x + z * z, x * x + y * y])
        return Inertial(mass, np.array(pos, float), np.diag(d))

    @staticmethod
    def sphere(mass: float, r: float, pos: list[float]) -> "Inertial":
        return Inertial(mass, np.array(pos, float), np.eye(3) * 0.4 * mass * r * r)

    @staticmethod
    def rod_z(mass: float, length: float, r: float, top: list[float]) -> "Inertial":
        """Solid cylinder of radius r hanging down from ``top`` along -z."""
        ixx = mass * (3 * r * r + length * length) / 12.0
        com = np.array(top, float) - np.array([0.0, 0.0, length / 2])
        return Inertial(mass, com, np.diag([ixx, ixx, 0.5 * mass * r * r]))

    def __add__(self, other: "Inertial") -> "Inertial":
        m = self.mass + other.mass
        com = (self.mass * self.com + other.mass * other.com) / m
        total = np.zeros((3, 3))
        for part in (self, other):
            d = part.com - com
            total += part.inertia + part.mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))
        return Inertial(m, com, total)

    def xml(self) -> str:
        i = np.where(np.abs(self.inertia) < 1e-12, 0.0, self.inertia)
        full = f"{i[0,0]:.6g} {i[1,1]:.6g} {i[2,2]:.6g} {i[0,1]:.6g} {i[0,2]:.6g} {i[1,2]:.6g}"
        c = self.com
        return f'<inertial pos="{c[0]:.6g} {c[1]:.6g} {c[2]:.6g}" mass="{self.mass:.6g}" fullinertia="{full}"/>'


def _f(*xs: float) -> str:
    return " ".join(f"{x:.6g}" for x in xs)


STANDING_CLEARANCE = 0.002  # m: the feet start this far above the ground (no initial penetration)


def initial_base_height(p: RobotParams) -> float:
    """Base height the robot starts at, m: the standing height plus STANDING_CLEARANCE."""
    return standing_height(p) + STANDING_CLEARANCE


def standing_height(p: RobotParams) -> float:
    """Base-origin height (m) with the feet flat on the ground in the default pose."""
    lg = p.leg
    hip = p.default_pose["hip_pitch"]
    knee_abs = hip + p.default_pose["knee_pitch"]
    return -lg["hip_offset_z"] + lg["thigh_length"] * np.cos(hip) + lg["shank_length"] * np.cos(knee_abs) + lg["foot_drop"]


def _leg_xml(p: RobotParams, side: str, ind: str) -> list[str]:
    lg = p.leg
    y = lg["hip_offset_y"] * (1 if side == "left" else -1)
    out: list[str] = []
    depth = [ind]

    def open_body(name: str, pos: str, joint: str, inertial: Inertial, geoms: list[str]) -> None:
        d = depth[-1]
        lo, hi = p.joint_range(side, joint)
        out.append(f'{d}<body name="{side}_{name}" pos="{pos}">')
        out.append(f'{d}  {inertial.xml()}')
        out.append(f'{d}  <joint name="{side}_{joint}" axis="{AXES[joint]}" range="{_f(lo, hi)}"/>')
        out.extend(f"{d}  {g}" for g in geoms)
        depth.append(d + "  ")

    open_body("hip_pitch_link", _f(0, y, lg["hip_offset_z"]), "hip_pitch",
              Inertial.sphere(lg["hip_link_mass"], 0.04, [0, 0, 0]), [])
    open_body("hip_roll_link", "0 0 0", "hip_roll", Inertial.sphere(lg["hip_roll_link_mass"], 0.04, [0, 0, 0]),
              [f'<geom name="{side}_hip" type="sphere" size="0.05" rgba="0.5 0.5 0.6 1"/>'])
    L, r = lg["thigh_length"], lg["thigh_radius"]
    open_body("thigh", "0 0 0", "hip_yaw", Inertial.rod_z(lg["thigh_mass"], L, r, [0, 0, 0]),
              [f'<geom name="{side}_thigh" type="capsule" fromto="0 0 -0.06 0 0 {_f(-L + 0.04)}" size="{_f(r)}" rgba="0.3 0.4 0.7 1"/>'])
    L2, r2 = lg["shank_length"], lg["shank_radius"]
    open_body("shank", _f(0, 0, -L), "knee_pitch", Inertial.rod_z(lg["shank_mass"], L2, r2, [0, 0, 0]),
              [f'<geom name="{side}_shank" type="capsule" fromto="0 0 -0.04 0 0 {_f(-L2 + 0.05)}" size="{_f(r2)}" rgba="0.3 0.4 0.7 1"/>'])
    fx, fy, fz = lg["foot_size"]
    fpos = [lg["foot_offset_x"], 0.0, -lg["foot_drop"] + fz / 2]
    open_body("foot", _f(0, 0, -L2), "ankle_pitch", Inertial.box(lg["foot_mass"], [fx, fy, fz], fpos),
              [f'<geom name="{side}_foot" type="box" size="{_f(fx / 2, fy / 2, fz / 2)}" pos="{_f(*fpos)}" '
               f'friction="{_f(p.contact["friction"])} 0.005 0.0001" rgba="0.2 0.2 0.2 1"/>'])
    for d in reversed(depth[1:]):
        out.append(f"{d[:-2]}</body>")
    return out


def torso_inertial(p: RobotParams) -> Inertial:
    """Composite inertial of trunk box, head sphere and the two arm rods (base frame)."""
    t = p.torso
    sx, sy, sz = t["size"]
    top = t["center_z"] + sz / 2
    body = Inertial.box(t["mass"], t["size"], [0, 0, t["center_z"]])
    body = body + Inertial.sphere(t["head_mass"], t["head_radius"], [0, 0, top + t["head_radius"] + 0.02])
    for s in (1, -1):
        body = body + Inertial.rod_z(t["arm_mass"], t["arm_length"], t["arm_radius"],
                                     [0, s * (sy / 2 + t["arm_radius"] + 0.01), top - 0.04])
    return body


def mjcf_string(p: RobotParams) -> str:
    """The robot's MJCF document (floor named ``FLOOR_NAME``; no MuJoCo actuators: torques come
    from the actuator chain through ``joint_f``)."""
    t, jt = p.torso, p.joints
    sx, sy, sz = t["size"]
    top = t["center_z"] + sz / 2
    z0 = initial_base_height(p)
    arm_y = sy / 2 + t["arm_radius"] + 0.01
    lines = [
        f'<mujoco model="{p.name}">',
        "  <!-- generated by `python -m legged_tendon.assets.generate` from robot.toml: do not edit -->",
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.00125" integrator="implicitfast"/>',
        "  <default>",
        f'    <joint damping="{_f(jt["damping"])}" armature="{_f(jt["armature"])}" frictionloss="{_f(jt["friction"])}"/>',
        '    <geom density="0" condim="3"/>',
        "  </default>",
        "  <worldbody>",
        f'    <geom name="{FLOOR_NAME}" type="plane" size="0 0 0.05" rgba="0.8 0.8 0.8 1"/>',
        f'    <body name="base" pos="0 0 {_f(z0)}">',
        '      <freejoint name="root"/>',
        f"      {torso_inertial(p).xml()}",
        f'      <geom name="torso" type="box" size="{_f(sx / 2, sy / 2, sz / 2)}" pos="0 0 {_f(t["center_z"])}" rgba="0.7 0.7 0.75 1"/>',
        f'      <geom name="head" type="sphere" size="{_f(t["head_radius"])}" pos="0 0 {_f(top + t["head_radius"] + 0.02)}" rgba="0.7 0.7 0.75 1"/>',
    ]
    for s, name in ((1, "left_arm"), (-1, "right_arm")):
        lines.append(f'      <geom name="{name}" type="capsule" fromto="0 {_f(s * arm_y)} {_f(top - 0.04 - t["arm_radius"])} '
                     f'0 {_f(s * arm_y)} {_f(top - 0.04 - t["arm_length"] + t["arm_radius"])}" size="{_f(t["arm_radius"])}" rgba="0.6 0.6 0.65 1"/>')
    for side in LEG_NAMES:
        lines += _leg_xml(p, side, "      ")
    lines += ["    </body>", "  </worldbody>", "</mujoco>", ""]
    return "\n".join(lines)


def joint_names() -> list[str]:
    """DOF names in Newton order: left leg then right leg, JOINT_NAMES within a leg."""
    return [f"{side}_{j}" for side in LEG_NAMES for j in JOINT_NAMES]
