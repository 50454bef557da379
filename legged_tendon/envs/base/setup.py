"""The robot set-up a task config describes, shared by the env and the workbench's Newton replay.

``RobotSetup.from_cfg(cfg)`` reads the robot folder (``asset.robot``): the robot parameters, the MJCF
(its hinge joints, in document order, are the actuated joints), the actuator file (``actuator.file``
or the robot's own ``actuators.toml``) and derives the default pose, the joint limits, the base height
the worlds start at, the per-joint gains and the actuator spec (``actuator.ActuatorSpec``, effects of
the file included). Time steps have one name each:

    physics_dt   the physics substep, s (``sim.physics_dt``)
    control_dt   the policy step = physics_dt * decimation, s
    (sample_dt   a measurement log's sample period: the workbench's, not the env's)
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from legged_tendon import ROBOTS_DIR
from legged_tendon.actuator.modes import BOUND_MODES
from legged_tendon.actuator.spec import ActuatorSpec, ChainUse
from legged_tendon.assets.actuator_params import ActuatorParams, load_actuator_params
from legged_tendon.assets.mjcf_writer import initial_base_height
from legged_tendon.assets.robot_params import JOINT_NAMES, LEG_NAMES, RobotParams, load_robot_params
from legged_tendon.envs.base.config import Cfg, ConfigError


def mjcf_joint_names(path: Path) -> tuple[str, ...]:
    """Names of the MJCF's actuated (hinge/slide) joints in document order (Newton's DOF order)."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(f"asset: cannot read the MJCF {path} ({exc})") from None
    names = [j.get("name") for j in root.iter("joint") if j.get("name") and j.get("type", "hinge") in ("hinge", "slide")]
    if not names:
        raise ConfigError(f"asset: the MJCF {path} has no named hinge joints")
    return tuple(names)


def resolve_actuator_file(value: Any, robot_folder: Path) -> Path:
    """The actuator file a config names: None = the robot's ``actuators.toml``; a relative path is looked up
    from the current directory, then in the robot folder. ConfigError names both when it is missing."""
    if value is None:
        return robot_folder / "actuators.toml"
    if not isinstance(value, (str, Path)) or not str(value):
        raise ConfigError(f"actuator.file: expected a path to an actuators .toml file, got {value!r}")
    p = Path(value).expanduser()
    for cand in (p,) if p.is_absolute() else (p, robot_folder / p):
        if cand.is_file():
            return cand.resolve()
    where = str(p) if p.is_absolute() else f"{p.resolve()} or {robot_folder / p}"
    raise ConfigError(f"actuator.file: no file {where}")


def _per_joint(d: Any, key: str) -> np.ndarray:
    if not isinstance(d, (dict, Cfg)):
        raise ConfigError(f"{key}: expected a table joint -> value, got {d!r}")
    unknown = set(d) - set(JOINT_NAMES)
    if unknown:
        raise ConfigError(f"{key}: unknown joints {sorted(unknown)} (joints: {', '.join(JOINT_NAMES)})")
    missing = [j for j in JOINT_NAMES if j not in d]
    if missing:
        raise ConfigError(f"{key}: no value for {missing}")
    return np.array([float(d[j]) for j in JOINT_NAMES])


@dataclass(frozen=True)
class RobotSetup:
    """Everything the simulator and the workbench's replay need to set up the robot of a task config.

    Attributes:
        robot: robot parameters (robot.toml).
        actuator_file: the actuator parameter file used.
        actuator_params: its contents (``actuator.bound_mode`` applied).
        mjcf_path: the robot's MJCF.
        joint_names: actuated joints, from the MJCF (left leg, then right).
        default_q: (D,) default pose, rad.
        joint_limits: (D, 2) joint ranges, rad.
        base_height: base height the worlds start at, m (``assets.mjcf_writer.initial_base_height``: the
            standing height + STANDING_CLEARANCE, unless ``init_state.base_height`` sets it).
        physics_dt, control_dt: s; decimation: physics substeps per control step.
        spec: the actuator spec (the file's effects included).
    """

    robot: RobotParams
    actuator_file: Path
    actuator_params: ActuatorParams
    mjcf_path: Path
    joint_names: tuple[str, ...]
    default_q: np.ndarray
    joint_limits: np.ndarray
    base_height: float
    physics_dt: float
    control_dt: float
    decimation: int
    spec: ActuatorSpec

    @property
    def num_dof(self) -> int:
        return len(self.joint_names)

    @classmethod
    def from_cfg(cls, cfg: Cfg) -> RobotSetup:
        """The set-up of a resolved env config; ConfigError with a one-line reason."""
        folder = ROBOTS_DIR / cfg.asset.robot
        if not folder.is_dir():
            raise ConfigError(f"asset.robot: no robot folder {folder}")
        robot = load_robot_params(folder / "robot.toml")
        act_file = resolve_actuator_file(cfg.actuator.file, folder)
        params = load_actuator_params(act_file)
        if cfg.actuator.bound_mode is not None:
            if cfg.actuator.bound_mode not in BOUND_MODES:
                raise ConfigError(f"actuator.bound_mode: expected one of {BOUND_MODES} or None, got "
                                  f"{cfg.actuator.bound_mode!r}")
            params = params.replace(bound_mode=cfg.actuator.bound_mode)
        mjcf = folder / f"{robot.name}.xml"
        names = mjcf_joint_names(mjcf)
        expect = tuple(f"{s}_{j}" for s in LEG_NAMES for j in JOINT_NAMES)
        if names != expect:
            raise ConfigError(f"asset: MJCF joints {list(names)} are not the robot's {list(expect)} in that order")
        split = [n.split("_", 1) for n in names]
        default_q = np.array([robot.default_angle(s, j) for s, j in split])
        limits = np.array([robot.joint_range(s, j) for s, j in split])
        h = cfg.init_state.base_height
        base_height = float(initial_base_height(robot) if h is None else h)
        dec = cfg.control.decimation
        if isinstance(dec, bool) or not isinstance(dec, int) or dec < 1:
            raise ConfigError(f"control.decimation: expected an integer >= 1, got {dec!r}")
        physics_dt = float(cfg.sim.physics_dt)
        c = cfg.control
        scale = c.action_scale if c.control_type == "P" else c.torque_scale
        try:
            use = ChainUse(model=cfg.actuator.model, control_type=c.control_type, clip_mode=cfg.actuator.clip_mode,
                           elastic=cfg.actuator.elastic, apply_motor_error=bool(cfg.actuator.apply_motor_error),
                           action_scale=(float(scale),) * len(JOINT_NAMES),
                           kp=tuple(_per_joint(c.stiffness, "control.stiffness")),
                           kd=tuple(_per_joint(c.damping, "control.damping")), default_q=tuple(default_q))
        except (TypeError, ValueError) as exc:
            raise ConfigError(str(exc)) from None
        try:
            spec = ActuatorSpec.build(params, use, num_legs=len(LEG_NAMES), joint_names=names)
        except ValueError as exc:
            raise ConfigError(f"actuator.file {act_file}: {exc}") from None
        return cls(robot=robot, actuator_file=act_file, actuator_params=params, mjcf_path=mjcf, joint_names=names,
                   default_q=default_q, joint_limits=limits, base_height=base_height, physics_dt=physics_dt,
                   control_dt=physics_dt * dec, decimation=dec, spec=spec)
