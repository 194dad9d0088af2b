"""The live system: camera or replay -> presence -> consent -> policy -> robot, at 10 fps."""

from sayhi.runtime._robot import ROBOT_KINDS, Robot, RobotEvent, open_robot

__all__ = ["ROBOT_KINDS", "Robot", "RobotEvent", "open_robot"]
