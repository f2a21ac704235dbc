"""Names of the cell model's joints, actuators, sites, bodies, geoms and sensors, in one place."""

from __future__ import annotations

from pathlib import Path

# The robot's names are defined beside the controller's model (one definition), re-exported here.
from controllers.robot_names import ARM_JOINTS, FT_SITE, ROBOT_MJCF, STROKE_JOINT, TCP_SITE  # noqa: F401

ASSETS_DIR = Path(__file__).resolve().parent.parent / "assets"
"""The repository's assets folder."""

SPINDLE_JOINT = "spindle_rotor"
"""Hinge of the disc about the spindle axis."""

FORCE_ACTUATOR = "fca"
"""Pneumatic force actuator on the stroke joint (first-order lag, force command [N])."""
SPINDLE_ACTUATOR = "spindle_motor"
"""Spindle motor torque [N m]."""

FLANGE_SITE = "flange"
"""Robot flange frame (UR tool flange)."""

SPINDLE_BODY = "spindle"
"""Spindle housing, the body the force sensor carries."""
DISC_BODY = "disc"
"""Rotating sanding disc."""
DISC_GEOM = "disc"
"""Disc-and-pad collision geom (cylinder)."""
PROXY_BODY = "surface_proxy"
"""Mocap body carrying the local tangent plane of the cabin surface under the disc."""
PROXY_GEOM = "surface_proxy"
"""Plane geom the disc collides with (the only contact pair of the cell)."""
CABIN_BODY = "cabin"
"""Static body holding the cabin section's visual mesh."""
CABIN_MESH = "cabin_surface"
"""Mesh asset of the cabin section surface."""
BENCH_GEOM = "workbench"
"""Workbench top (visual)."""

SENSOR_FORCE = "ft_force"
"""3-axis force of the carriage on the spindle, in the sensor frame [N]."""
SENSOR_TORQUE = "ft_torque"
"""3-axis torque at the sensor frame [N m]."""
SENSOR_STROKE = "fca_stroke"
"""Stroke position of the carriage [m]."""
SENSOR_SPINDLE_SPEED = "spindle_speed"
"""Disc speed about the spindle axis [rad/s]."""
SENSOR_TOUCH = "disc_touch"
"""Sum of normal contact forces on the disc [N] (the simulated contact, not the sensor)."""
