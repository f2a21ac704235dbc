"""Safety limits of the HIL supervisor and watchdog, loaded and validated from TOML."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.errors import ConfigError, check_range

#: The shipped limits.
DEFAULT_LIMITS = Path(__file__).resolve().parents[2] / "assets" / "hil" / "limits.toml"


@dataclass(frozen=True)
class SafetyLimits:
    """Every limit the supervisor and the watchdog enforce (units in the field names)."""

    force_min_n: float = 15.0
    force_max_n: float = 65.0
    spindle_max_rpm: float = 600.0
    q_min_rad: tuple[float, ...] = (-6.2832,) * 6
    q_max_rad: tuple[float, ...] = (6.2832,) * 6
    qd_max_rad_s: tuple[float, ...] = (1.0,) * 6
    workspace_min_m: tuple[float, ...] = (-0.95, -0.95, 0.02)
    workspace_max_m: tuple[float, ...] = (0.95, 0.95, 1.2)
    retract_m: float = 0.03
    retract_speed_m_s: float = 0.05
    spindle_stopped_rpm: float = 5.0
    safe_stop_timeout_s: float = 3.0
    stall_cycles: int = 3

    def __post_init__(self) -> None:
        check_range("force.min_n", self.force_min_n, 0.0, 1000.0, "N")
        check_range("force.max_n", self.force_max_n, self.force_min_n, 1000.0, "N")
        check_range("spindle.max_rpm", self.spindle_max_rpm, 0.0, 30000.0, "rpm")
        for name, v, n in (
            ("joints.position_min_rad", self.q_min_rad, 6),
            ("joints.position_max_rad", self.q_max_rad, 6),
            ("joints.velocity_max_rad_s", self.qd_max_rad_s, 6),
            ("workspace.min_m", self.workspace_min_m, 3),
            ("workspace.max_m", self.workspace_max_m, 3),
        ):
            a = np.asarray(v, dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ConfigError(f"{name} = {list(v)!r} must be {n} finite numbers")
        if np.any(np.asarray(self.q_min_rad) >= np.asarray(self.q_max_rad)):
            raise ConfigError("joints.position_min_rad must lie below position_max_rad")
        if np.any(np.asarray(self.qd_max_rad_s) <= 0):
            raise ConfigError(f"joints.velocity_max_rad_s = {list(self.qd_max_rad_s)} must be > 0")
        if np.any(np.asarray(self.workspace_min_m) >= np.asarray(self.workspace_max_m)):
            raise ConfigError("workspace.min_m must lie below workspace.max_m")
        check_range("safe_stop.retract_m", self.retract_m, 0.0, 0.5, "m")
        check_range("safe_stop.retract_speed_m_s", self.retract_speed_m_s, 1e-3, 1.0, "m/s")
        check_range("safe_stop.spindle_stopped_rpm", self.spindle_stopped_rpm, 0.0, 100.0, "rpm")
        check_range("safe_stop.timeout_s", self.safe_stop_timeout_s, 0.1, 60.0, "s")
        check_range("safe_stop.stall_cycles", self.stall_cycles, 1, 1000)


def load_limits(path: str | Path | None = None) -> SafetyLimits:
    """Load the limits from TOML (``assets/hil/limits.toml`` when None).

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
    table = {
        ("force", "min_n"): "force_min_n",
        ("force", "max_n"): "force_max_n",
        ("spindle", "max_rpm"): "spindle_max_rpm",
        ("joints", "position_min_rad"): "q_min_rad",
        ("joints", "position_max_rad"): "q_max_rad",
        ("joints", "velocity_max_rad_s"): "qd_max_rad_s",
        ("workspace", "min_m"): "workspace_min_m",
        ("workspace", "max_m"): "workspace_max_m",
        ("safe_stop", "retract_m"): "retract_m",
        ("safe_stop", "retract_speed_m_s"): "retract_speed_m_s",
        ("safe_stop", "spindle_stopped_rpm"): "spindle_stopped_rpm",
        ("safe_stop", "timeout_s"): "safe_stop_timeout_s",
        ("safe_stop", "stall_cycles"): "stall_cycles",
    }
    kwargs = {}
    for (section, key), field in table.items():
        value = doc.get(section, {}).get(key)
        if value is None:
            continue
        kwargs[field] = tuple(value) if isinstance(value, list) else value
    known = {s for s, _ in table} | {"format_version"}
    extra = sorted(set(doc) - known)
    if extra:
        raise ConfigError(f"{path}: unknown section {extra[0]!r}; known: {', '.join(sorted(known))}")
    return SafetyLimits(**kwargs)
