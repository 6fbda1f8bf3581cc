"""Robot models: loading URDF/MJCF with a free-flyer root, the shipped reference robot."""

from breve.model.loader import NAMED_ROBOTS, BusBox, RobotModel, load_robot, robot_from_spec
from breve.model.reference_robot import ROBOTS_DIR

__all__ = ["NAMED_ROBOTS", "ROBOTS_DIR", "BusBox", "RobotModel", "load_robot", "robot_from_spec"]
