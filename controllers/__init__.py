"""Controllers: robot model, joint, force and spindle loops, safety limits, raster, IK, timing."""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "RobotModel": "controllers.robot_model",
    "ToolParams": "controllers.robot_model",
    "JointController": "controllers.joint_control",
    "JointGains": "controllers.joint_control",
    "ForceController": "controllers.force_control",
    "ForceGains": "controllers.force_control",
    "SpindleController": "controllers.spindle",
    "SpindleGains": "controllers.spindle",
    "SetpointLimits": "controllers.safety",
    "FORCE_LIMITS_N": "controllers.safety",
    "SPINDLE_LIMITS_RPM": "controllers.safety",
    "check_joint_speeds": "controllers.safety",
    "IKConfig": "controllers.ik",
    "PathIK": "controllers.ik",
    "target_rotation": "controllers.ik",
    "KIND_NAMES": "controllers.raster",
    "RasterConfig": "controllers.raster",
    "RasterLine": "controllers.raster",
    "ZonePath": "controllers.raster",
    "line_spacing_mm": "controllers.raster",
    "raster_lines": "controllers.raster",
    "plan_zone": "controllers.raster",
    "TimingConfig": "controllers.timing",
    "TimedPath": "controllers.timing",
    "time_path": "controllers.timing",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import a public name on first use, so that ``import controllers`` stays light."""
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'controllers' has no attribute {name!r}")
