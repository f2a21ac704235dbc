"""Safety limits of the cell: force and spindle commands and tool poses outside them are refused."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.errors import SafetyLimitError
from models.process import FORCE_RANGE_N, SPINDLE_RANGE_RPM

FORCE_LIMITS_N = FORCE_RANGE_N
"""Contact force the force actuator may be commanded [N] (the process range, 15-65 N)."""
SPINDLE_LIMITS_RPM = SPINDLE_RANGE_RPM
"""Spindle speed the spindle may be commanded [rpm] (100-600 rpm)."""


@dataclass(frozen=True)
class SetpointLimits:
    """Limits of the set-points the cell's own loops accept: force, spindle speed, tool pose.

    The episode's loops refuse a set-point outside them (SafetyLimitError); the hardware
    boundary's ``cell.hardware.limits.HardwareLimits`` derive from them and may only narrow them.

    Attributes:
        force_n: Allowed force command (low, high) [N].
        spindle_rpm: Allowed spindle speed (low, high) [rpm].
        workspace_x_m: Allowed tool x in the robot base frame (low, high) [m].
        workspace_y_m: Allowed tool y [m].
        workspace_z_m: Allowed tool z [m] (the bench top is below, the cell roof above).
        reach_m: Allowed distance of the tool from the shoulder joint (low, high) [m]:
            the UR5e's 0.85 m reach plus the tool's length, and a keep-out around the base.
        shoulder_m: Shoulder joint centre in the base frame [m].
    """

    force_n: tuple[float, float] = FORCE_LIMITS_N
    spindle_rpm: tuple[float, float] = SPINDLE_LIMITS_RPM
    workspace_x_m: tuple[float, float] = (-0.9, 0.9)
    workspace_y_m: tuple[float, float] = (-0.9, 0.9)
    workspace_z_m: tuple[float, float] = (-0.2, 0.9)
    reach_m: tuple[float, float] = (0.2, 1.05)
    shoulder_m: tuple[float, float, float] = (0.0, 0.0, 0.1625)

    def check_force(self, force_n: float) -> float:
        """Return a force command [N] inside the limits or raise SafetyLimitError naming it."""
        return _check("force command", force_n, self.force_n, "N")

    def check_spindle(self, spindle_rpm: float) -> float:
        """Return a spindle speed [rpm] inside the limits or raise SafetyLimitError naming it."""
        return _check("spindle speed command", spindle_rpm, self.spindle_rpm, "rpm")

    def check_pose(self, position_m: np.ndarray) -> np.ndarray:
        """Return a tool position [m] inside the workspace or raise SafetyLimitError naming it.

        Args:
            position_m: Tool-frame origin in the robot base frame [m], (3,).

        Returns:
            The position as a float array, (3,).
        """
        p = np.asarray(position_m, dtype=float)
        if p.shape != (3,):
            raise SafetyLimitError(f"tool position must have shape (3,), got {p.shape}")
        for axis, value, limits in zip("xyz", p, (self.workspace_x_m, self.workspace_y_m, self.workspace_z_m)):
            _check(f"tool pose {axis}", float(value), limits, "m")
        reach = math.dist(p.tolist(), self.shoulder_m)
        _check("tool pose reach from the shoulder", reach, self.reach_m, "m")
        return p


def check_joint_speeds(v_ref: np.ndarray, limit: np.ndarray, joints: tuple[str, ...]) -> None:
    """Refuse a joint velocity reference above the joints' velocity limits.

    Args:
        v_ref: Velocity references [rad/s], (N, J).
        limit: Velocity limit per joint [rad/s], (J,).
        joints: Joint names, for the message.
    """
    v = np.abs(np.asarray(v_ref, dtype=float)).max(axis=0)
    for name, value, lim in zip(joints, v, np.asarray(limit, dtype=float)):
        _check(f"joint speed {name}", float(value), (0.0, float(lim)), "rad/s")


def _check(field: str, value: float, limits: tuple[float, float], unit: str) -> float:
    """Return ``value`` as float when inside ``limits`` or raise SafetyLimitError."""
    low, high = limits
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise SafetyLimitError(f"{field} = {value!r} must be a number in [{low:g}, {high:g}] {unit}")
    v = float(value)
    if not low <= v <= high:  # also refuses NaN
        raise SafetyLimitError(
            f"{field} = {v:.6g} {unit} is outside the safety limits; allowed [{low:g}, {high:g}] {unit}"
        )
    return v
