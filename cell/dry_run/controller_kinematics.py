"""The controller's robot model as the dry run's kinematics (Pinocchio, from the MJCF)."""

from __future__ import annotations

import numpy as np

from cell.dry_run.kinematics import DHArm, ToolKinematics
from controllers.ik import IKConfig
from controllers.robot_model import controller_model
from models.errors import ConfigError


class ControllerKinematics:
    """The controller's Pinocchio model (``controllers.robot_model``, built from the MJCF).

    The tool-centre point is taken with the force actuator's carriage at the stroke the
    path IK plans at (``controllers.ik.IKConfig.stroke_m``, mid-stroke), so tool positions
    here are the planner's TCP positions.
    """

    def __init__(self, robot=None, stroke_m: float | None = None):
        """Wrap a ``RobotModel``.

        Args:
            robot: The model; the cell's controller model when None.
            stroke_m: Carriage stroke of the TCP [m]; the IK's working point when None.
        """
        self.robot = controller_model() if robot is None else robot
        self.stroke_m = float(IKConfig().stroke_m if stroke_m is None else stroke_m)

    def tool_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        rot, pos = self.robot.frame_pose(self.robot.full_q(np.asarray(q, dtype=float), self.stroke_m))
        return pos, rot

    def tool_position(self, q) -> np.ndarray:
        return self.tool_pose(q)[0]


def make_kinematics(name: str = "controller") -> ToolKinematics:
    """Return ``controller`` (the Pinocchio model from the MJCF, the default) or ``stand-in`` (DH arm)."""
    if name == "stand-in":
        return DHArm()
    if name == "controller":
        return ControllerKinematics()
    raise ConfigError(f"unknown kinematics {name!r}; known: controller, stand-in")
