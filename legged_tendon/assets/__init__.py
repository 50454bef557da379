"""Robot assets: parameter files, their validated loaders and the MJCF/USD generator."""

from legged_tendon.assets.actuator_params import ActuatorParams, load_actuator_params
from legged_tendon.assets.robot_params import RobotParams, load_robot_params, robot_dir

__all__ = ["ActuatorParams", "RobotParams", "load_actuator_params", "load_robot_params", "robot_dir"]
