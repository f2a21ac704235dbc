"""Limits of the hardware boundary: what the supervisor sends, how stale a readback may get, the safe stop."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from cell.hardware.validation import StrictModel, read_toml, validate
from controllers.safety import SetpointLimits
from models.errors import ConfigError, check_range
from models.process import FEED_RANGE_MM_S

#: The shipped limits.
DEFAULT_LIMITS = Path(__file__).resolve().parents[2] / "assets" / "hil" / "limits.toml"

CELL = SetpointLimits()
"""The cell's own set-point limits (``controllers.safety``): the one source of force, spindle and workspace."""

_BOX_MIN = (CELL.workspace_x_m[0], CELL.workspace_y_m[0], CELL.workspace_z_m[0])
_BOX_MAX = (CELL.workspace_x_m[1], CELL.workspace_y_m[1], CELL.workspace_z_m[1])

DEVICES = ("arm", "spindle", "actuator")
"""The devices behind the boundary, each with its own stall limit."""
BLIND_TRAVEL_MM = 1.0
"""Tool travel the controller may let pass without a fresh readback [mm]: the spacing at which
``cell.loop.CellLoop.check_path`` checks a path with the controller's kinematics."""
STALL_LIMIT_MS = 1e3 * BLIND_TRAVEL_MM / FEED_RANGE_MM_S[1]
"""Default stall limit of every device [ms]: the time the tool takes at the fastest feed
(10 mm/s) to travel ``BLIND_TRAVEL_MM``, i.e. 100 ms. It is also half the spindle's and the
actuator's own communication timeouts (``registers.toml``, 200 ms), so the cell's coordinated
stop begins before a drive stops on its own, and twice the longest stops this kind of shared VM
imposes on a process (up to about 50 ms, measured by ``bench/timer_peer.py``)."""


@dataclass(frozen=True)
class HardwareLimits:
    """Every limit the supervisor and the watchdog enforce (units in the field names).

    Force, spindle and workspace come from the cell's set-point limits (``controllers.safety``,
    the values the episode's loops enforce): by default they are equal to them, and a limits
    file may only narrow them (a wider value is refused, naming the field and the cell's range).
    One deliberate difference: the cell refuses spindle set-points below 100 rpm while
    grinding, but the drive must be allowed to ramp down, so the supervisor passes 0 to
    ``spindle_max_rpm`` while the spindle is enabled (the dry run's grinding set-points are
    checked against the cell's 100-600 rpm when the trajectory is built). Joint limits,
    retract, stall limits and safe-stop settings are the boundary's own.

    ``stall_limit_ms`` maps each device to the age its readback may reach before the safe stop
    starts [ms] (see ``STALL_LIMIT_MS`` for the default's reason); the age is measured from the
    sending of the command the readback answers, so it grows alike whether the device, the link
    or the controller's own loop stalled.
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
    stall_limit_ms: Mapping[str, float] = field(default_factory=lambda: dict.fromkeys(DEVICES, STALL_LIMIT_MS))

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
        bad = [i for i in range(6) if self.q_min_rad[i] >= self.q_max_rad[i]]
        if bad:
            i = bad[0]
            raise ConfigError(
                f"joints.position_min_rad[{i}] = {self.q_min_rad[i]!r} rad must lie below "
                f"position_max_rad[{i}] = {self.q_max_rad[i]!r} rad"
            )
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
        if sorted(self.stall_limit_ms) != sorted(DEVICES):
            raise ConfigError(
                f"watchdog.stall_limit_ms names {sorted(self.stall_limit_ms)}; expected {sorted(DEVICES)}"
            )
        for d, ms in self.stall_limit_ms.items():
            check_range(f"watchdog.stall_limit_ms.{d}", ms, 1.0, 10_000.0, "ms")
        object.__setattr__(self, "stall_limit_ms", {d: float(self.stall_limit_ms[d]) for d in DEVICES})

    def stall_limit_s(self, device: str) -> float:
        """The stall limit of ``device`` [s]."""
        return 1e-3 * self.stall_limit_ms[device]

    def check_against(self, period_s: float, comm_timeouts_s: Mapping[str, float], source: str = "limits") -> None:
        """Refuse stall limits the run cannot keep or that would fire after the devices' own.

        Args:
            period_s: Control period [s]: a readback is one period old at best, so a limit
                must be at least two periods.
            comm_timeouts_s: Communication timeout of each Modbus drive [s] (its register
                map): the stall limit must be shorter, so the coordinated stop begins first.
            source: Where the limits came from, for the message.
        """
        for d, ms in self.stall_limit_ms.items():
            if ms < 2e3 * period_s:
                raise ConfigError(
                    f"{source}: watchdog.stall_limit_ms.{d} = {ms:g} ms is below two control periods "
                    f"({2e3 * period_s:g} ms at {1 / period_s:g} Hz); allowed >= {2e3 * period_s:g} ms"
                )
            t = comm_timeouts_s.get(d)
            if t is not None and ms >= 1e3 * t:
                raise ConfigError(
                    f"{source}: watchdog.stall_limit_ms.{d} = {ms:g} ms must be below the {d}'s own "
                    f"communication timeout ({1e3 * t:g} ms, register map), so that the cell's stop begins first"
                )


# The file's schema: one strict model per table (unknown tables and keys are refused).
_Ms = Annotated[float, Field(ge=1.0, le=10_000.0, allow_inf_nan=False)]


def _vec(n: int):
    return Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=n, max_length=n)]


class _Force(StrictModel):
    min_n: Annotated[float, Field(ge=CELL.force_n[0], le=CELL.force_n[1])] | None = None
    max_n: Annotated[float, Field(ge=CELL.force_n[0], le=CELL.force_n[1])] | None = None


class _Spindle(StrictModel):
    max_rpm: Annotated[float, Field(ge=CELL.spindle_rpm[0], le=CELL.spindle_rpm[1])] | None = None


class _Joints(StrictModel):
    position_min_rad: _vec(6) | None = None
    position_max_rad: _vec(6) | None = None
    velocity_max_rad_s: _vec(6) | None = None


class _Workspace(StrictModel):
    min_m: _vec(3) | None = None
    max_m: _vec(3) | None = None
    reach_m: _vec(2) | None = None


class _SafeStop(StrictModel):
    retract_m: Annotated[float, Field(ge=0.0, le=0.5)] | None = None
    retract_speed_m_s: Annotated[float, Field(ge=1e-3, le=1.0)] | None = None
    spindle_stopped_rpm: Annotated[float, Field(ge=0.0, le=100.0)] | None = None
    timeout_s: Annotated[float, Field(ge=0.1, le=60.0)] | None = None


class _StallLimits(StrictModel):
    arm: _Ms = STALL_LIMIT_MS
    spindle: _Ms = STALL_LIMIT_MS
    actuator: _Ms = STALL_LIMIT_MS


class _Watchdog(StrictModel):
    stall_limit_ms: _StallLimits = _StallLimits()


class LimitsFile(StrictModel):
    """The schema of ``assets/hil/limits.toml``."""

    format_version: Literal[1]
    force: _Force = _Force()
    spindle: _Spindle = _Spindle()
    joints: _Joints = _Joints()
    workspace: _Workspace = _Workspace()
    safe_stop: _SafeStop = _SafeStop()
    watchdog: _Watchdog = _Watchdog()


_FIELDS = {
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
}


def load_limits(path: str | Path | None = None) -> HardwareLimits:
    """Load the limits from TOML (``assets/hil/limits.toml`` when None).

    Values the file leaves out are the cell's (``controllers.safety``) or the boundary's
    defaults; values it gives may narrow the cell's limits, never widen them.

    Returns:
        The validated limits; errors name the file, the table and key, the value and what is
        allowed (an unknown table or key names the closest valid one).
    """
    path = Path(path) if path is not None else DEFAULT_LIMITS
    doc = validate(LimitsFile, read_toml(path, "safety limits"), str(path))
    kwargs: dict = {}
    for (table, key), name in _FIELDS.items():
        value = getattr(getattr(doc, table), key)
        if value is not None:
            kwargs[name] = tuple(value) if isinstance(value, list) else value
    kwargs["stall_limit_ms"] = doc.watchdog.stall_limit_ms.model_dump()
    try:
        return HardwareLimits(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
