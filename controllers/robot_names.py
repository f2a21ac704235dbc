"""Names of the cell robot's MJCF file, joints and frames, as the controller's model reads them.

``cell.names`` re-exports these (one definition), beside the names only the MuJoCo cell uses.
"""

from __future__ import annotations

from pathlib import Path

ROBOT_MJCF = Path(__file__).resolve().parent.parent / "assets" / "mjcf" / "ur5e_grinder.xml"
"""MJCF of the arm with force actuator, spindle and disc; the plant and the controller's model read it."""
ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
"""The six arm joints, base to flange (also the names of their torque motors)."""
STROKE_JOINT = "fca_stroke"
"""Prismatic joint of the force actuator's carriage (0 = retracted) [m]."""
TCP_SITE = "tcp"
"""Tool frame at the pressed rim point: z along the actuator axis, x from disc centre to it (feed, u)."""
FT_SITE = "ft_sensor"
"""Force sensor frame at the spindle mount."""
