"""Safety limits of the HIL supervisor and watchdog, derived from the cell's limits and a TOML file."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from controllers.safety import SafetyLimits as CellLimits
from models.errors import ConfigError, check_range

#: The shipped limits.
DEFAULT_LIMITS = Path(__file__).resolve().parents[2] / "assets" / "hil" / "limits.toml"

CELL = CellLimits()
"""The cell's own limits (``controllers.safety``): the one source of force, spindle and workspace."""

_BOX_MIN = (CELL.workspace_x_m[0], CELL.workspace_y_m[0], CELL.workspace_z_m[0])
_BOX_MAX = (CELL.workspace_x_m[1], CELL.workspace_y_m[1], CELL.workspace_z_m[1])


@dataclass(frozen=True)
class SafetyLimits:
    """Every limit the supervisor and the watchdog enforce (units in the field names).

    Force, spindle and workspace come from the cell's limits (``controllers.safety``, the
    values the episode's loops enforce): by default they are equal to them, and a limits file
    may only narrow them (a wider value is refused, naming the field and the cell's range).
    One deliberate difference: the cell refuses spindle set-points below 100 rpm while
    grinding, but the drive must be allowed to ramp down, so the supervisor passes 0 to
    ``spindle_max_rpm`` while the spindle is enabled (the dry run's grinding set-points are
    checked against the cell's 100-600 rpm when the trajectory is built). Joint limits,
    retract and watchdog settings are the dry run's own.
    """

    force_min_n: float = CELL.force_n[0]
    force_max_n: float = CELL.force_n[1]
    spindle_max_rpm: float = CELL.spindle_rpm[1]
    q_min_rad: tuple[float, ...] = (-6.2832,) * 6
    q_max_rad: tuple[float, ...] = (6.2832,) * 6
    qd_max_rad_s: tuple[float, ...] = (1.0,) * 6
    workspace_min_m: tuple[float, ...] = _BOX_MIN
    workspace_max_m: tuple[float, ...] = _BOX_MAX
    reach_m: tuple[float, float] = CELL.reach_m
    shoulder_m: tuple[float, float, float] = CELL.shoulder_m
    retract_m: float = 0.03
    retract_speed_m_s: float = 0.05
    spindle_stopped_rpm: float = 5.0
    safe_stop_timeout_s: float = 3.0
    stall_cycles: int = 3

    def __post_init__(self) -> None:
        check_range("force.min_n", self.force_min_n, CELL.force_n[0], CELL.force_n[1], "N")
        check_range("force.max_n", self.force_max_n, self.force_min_n, CELL.force_n[1], "N")
        check_range("spindle.max_rpm", self.spindle_max_rpm, CELL.spindle_rpm[0], CELL.spindle_rpm[1], "rpm")
        for name, v, n in (
            ("joints.position_min_rad", self.q_min_rad, 6),
            ("joints.position_max_rad", self.q_max_rad, 6),
            ("joints.velocity_max_rad_s", self.qd_max_rad_s, 6),
            ("workspace.min_m", self.workspace_min_m, 3),
            ("workspace.max_m", self.workspace_max_m, 3),
            ("workspace.reach_m", self.reach_m, 2),
            ("workspace.shoulder_m", self.shoulder_m, 3),
        ):
            a = np.asarray(v, dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ConfigError(f"{name} = {list(v)!r} must be {n} finite numbers")
        if np.any(np.asarray(self.q_min_rad) >= np.asarray(self.q_max_rad)):
            raise ConfigError("joints.position_min_rad must lie below position_max_rad")
        if np.any(np.asarray(self.qd_max_rad_s) <= 0):
            raise ConfigError(f"joints.velocity_max_rad_s = {list(self.qd_max_rad_s)} must be > 0")
        for i, axis in enumerate("xyz"):
            lo, hi = _BOX_MIN[i], _BOX_MAX[i]
            check_range(f"workspace.min_m[{i}] ({axis})", self.workspace_min_m[i], lo, hi, "m")
            check_range(f"workspace.max_m[{i}] ({axis})", self.workspace_max_m[i], self.workspace_min_m[i], hi, "m")
        check_range("workspace.reach_m[0]", self.reach_m[0], CELL.reach_m[0], CELL.reach_m[1], "m")
        check_range("workspace.reach_m[1]", self.reach_m[1], self.reach_m[0], CELL.reach_m[1], "m")
        check_range("safe_stop.retract_m", self.retract_m, 0.0, 0.5, "m")
        check_range("safe_stop.retract_speed_m_s", self.retract_speed_m_s, 1e-3, 1.0, "m/s")
        check_range("safe_stop.spindle_stopped_rpm", self.spindle_stopped_rpm, 0.0, 100.0, "rpm")
        check_range("safe_stop.timeout_s", self.safe_stop_timeout_s, 0.1, 60.0, "s")
        check_range("safe_stop.stall_cycles", self.stall_cycles, 1, 1000)


_TABLE = {
    ("force", "min_n"): "force_min_n",
    ("force", "max_n"): "force_max_n",
    ("spindle", "max_rpm"): "spindle_max_rpm",
    ("joints", "position_min_rad"): "q_min_rad",
    ("joints", "position_max_rad"): "q_max_rad",
    ("joints", "velocity_max_rad_s"): "qd_max_rad_s",
    ("workspace", "min_m"): "workspace_min_m",
    ("workspace", "max_m"): "workspace_max_m",
    ("workspace", "reach_m"): "reach_m",
    ("safe_stop", "retract_m"): "retract_m",
    ("safe_stop", "retract_speed_m_s"): "retract_speed_m_s",
    ("safe_stop", "spindle_stopped_rpm"): "spindle_stopped_rpm",
    ("safe_stop", "timeout_s"): "safe_stop_timeout_s",
    ("safe_stop", "stall_cycles"): "stall_cycles",
}


def load_limits(path: str | Path | None = None) -> SafetyLimits:
    """Load the limits from TOML (``assets/hil/limits.toml`` when None).

    Values the file leaves out are the cell's (``controllers.safety``); values it gives may
    narrow the cell's limits, never widen them.

    Returns:
        The validated limits; errors name the field, the value and the allowed range.
    """
    path = Path(path) if path is not None else DEFAULT_LIMITS
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read safety limits {path}: {exc}") from exc
    if doc.get("format_version") != 1:
        raise ConfigError(f"{path}: format_version = {doc.get('format_version')!r}; expected 1")
    known = {s for s, _ in _TABLE} | {"format_version"}
    extra = sorted(set(doc) - known)
    if extra:
        raise ConfigError(f"{path}: unknown section {extra[0]!r}; known: {', '.join(sorted(known))}")
    kwargs = {}
    for section in known - {"format_version"}:
        keys = {k for s, k in _TABLE if s == section}
        bad = sorted(set(doc.get(section, {})) - keys)
        if bad:
            raise ConfigError(f"{path}: unknown key {section}.{bad[0]}; known: {', '.join(sorted(keys))}")
    for (section, key), name in _TABLE.items():
        value = doc.get(section, {}).get(key)
        if value is not None:
            kwargs[name] = tuple(value) if isinstance(value, list) else value
    return SafetyLimits(**kwargs)
