"""Limits of the hardware boundary: what the supervisor sends, how stale a readback may get, the safe stop.

``HardwareLimits`` is the schema of ``assets/hil/limits.toml`` (models.schema): one table per
dataclass below, each setting declared once with its type, range and unit, unknown tables and
keys refused with the closest valid name. The code reads the same names as the file
(``limits.force.max_n``, ``limits.watchdog.stall_limit_ms.arm``).
"""

import dataclasses
from pathlib import Path

from pydantic import model_validator

from controllers.safety import SetpointLimits
from models.errors import ConfigError, unknown_name
from models.process import FEED_RANGE_MM_S
from models.schema import Count, Invalid, Range, Real, Vector, read_toml, schema, validate

#: The shipped limits.
DEFAULT_LIMITS = Path(__file__).resolve().parents[2] / "assets" / "hil" / "limits.toml"

CELL = SetpointLimits()
"""The cell's own set-point limits (``controllers.safety``): the one source of force, spindle and workspace."""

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
JOINT_RANGE_RAD = 6.2832
"""Largest joint angle magnitude a limit may name [rad]: the MJCF's +-2 pi, rounded up."""
JOINT_SPEED_MAX_RAD_S = 3.1416
"""Largest joint speed limit [rad/s]: the MJCF's ``joint_velocity_limit`` (180 deg/s), rounded up."""

_X, _Y, _Z = CELL.workspace_x_m, CELL.workspace_y_m, CELL.workspace_z_m
BoxPoint = tuple[Real[_X[0], _X[1]], Real[_Y[0], _Y[1]], Real[_Z[0], _Z[1]]]
"""A point inside the cell's workspace box, arm base frame [m]."""
JointAngles = Vector[6, -JOINT_RANGE_RAD, JOINT_RANGE_RAD]
"""One angle per joint [rad]."""


@schema("force")
class ForceLimits:
    """``[force]``: the actuator's force set-points (the cell's 15-65 N, or narrower)."""

    min_n: Real[CELL.force_n[0], CELL.force_n[1]] = CELL.force_n[0]
    """Smallest non-zero set-point while enabled [N]; a smaller one is rejected (0 is sent)."""
    max_n: Real[CELL.force_n[0], CELL.force_n[1]] = CELL.force_n[1]
    """Largest set-point [N]; a larger one is clamped to it."""

    @model_validator(mode="after")
    def _ordered(self):
        if self.max_n < self.min_n:
            allowed = f"a finite number in [{self.min_n:g}, {CELL.force_n[1]:g}] N"
            raise Invalid(("max_n",), self.max_n, f"below force.min_n = {self.min_n:g} N", allowed)
        return self


@schema("spindle")
class SpindleLimits:
    """``[spindle]``: the spindle drive's speed set-points."""

    max_rpm: Real[CELL.spindle_rpm[0], CELL.spindle_rpm[1]] = CELL.spindle_rpm[1]
    """Largest speed set-point [rpm]; a larger one is clamped, a negative or NaN one rejected.
    The cell's 100 rpm floor is for grinding set-points (checked when a dry-run trajectory is
    built): the drive must be allowed to ramp down, so 0-100 rpm pass while it is enabled."""


@schema("joints")
class JointLimits:
    """``[joints]``: the arm's joint position limits and the dry run's joint speed limit."""

    position_min_rad: JointAngles = (-JOINT_RANGE_RAD,) * 6
    """Lowest angle of each joint [rad]."""
    position_max_rad: JointAngles = (JOINT_RANGE_RAD,) * 6
    """Highest angle of each joint [rad]; above its ``position_min_rad``."""
    velocity_max_rad_s: Vector[6, 1e-3, JOINT_SPEED_MAX_RAD_S] = (1.0,) * 6
    """Joint speed limit of each joint [rad/s]; a faster reference is clamped."""

    @model_validator(mode="after")
    def _ordered(self):
        for i, (lo, hi) in enumerate(zip(self.position_min_rad, self.position_max_rad)):
            if hi <= lo:
                allowed = f"a finite number in ({lo:g}, {JOINT_RANGE_RAD:g}] rad"
                raise Invalid(("position_max_rad", i), hi, f"not above position_min_rad[{i}] = {lo!r} rad", allowed)
        return self


@schema("workspace")
class WorkspaceLimits:
    """``[workspace]``: where the tool-centre point may go (the cell's box and reach shell, or narrower)."""

    min_m: BoxPoint = (_X[0], _Y[0], _Z[0])
    """Low corner of the box the tool must stay in, arm base frame [m]."""
    max_m: BoxPoint = (_X[1], _Y[1], _Z[1])
    """High corner of the box [m]; not below ``min_m`` on any axis."""
    reach_m: Range[CELL.reach_m[0], CELL.reach_m[1]] = CELL.reach_m
    """(low, high) distance of the tool from the shoulder [m]."""

    @model_validator(mode="after")
    def _ordered(self):
        for i, axis in enumerate("xyz"):
            lo, hi = self.min_m[i], self.max_m[i]
            if hi < lo:
                top = (_X, _Y, _Z)[i][1]
                allowed = f"a finite number in [{lo:g}, {top:g}] m"
                raise Invalid(("max_m", i), hi, f"below min_m[{i}] ({axis}) = {lo!r} m", allowed)
        return self

    @property
    def shoulder_m(self) -> tuple[float, float, float]:
        """Centre of the reach shell, the shoulder joint in the base frame [m] (the arm's, not a setting)."""
        return CELL.shoulder_m


@schema("safe_stop")
class SafeStopSettings:
    """``[safe_stop]``: the coordinated stop (retract, spindle ramp-down, zero force)."""

    retract_m: Real[0.0, 0.5] = 0.03
    """Retract distance along the surface normal [m]."""
    retract_speed_m_s: Real[1e-3, 1.0] = 0.05
    """Tool speed while retracting [m/s]."""
    spindle_stopped_rpm: Real[0.0, 100.0] = 5.0
    """The spindle counts as stopped below this [rpm]."""
    timeout_s: Real[0.1, 60.0] = 3.0
    """The safe stop ends after this even if a device never confirms [s]."""


@schema("watchdog.stall_limit_ms")
class StallLimits:
    """Age each device's readback may reach before the safe stop starts [ms] (see ``STALL_LIMIT_MS``)."""

    arm: Real[1.0, 10_000.0] = STALL_LIMIT_MS
    """The arm's joint stream [ms]."""
    spindle: Real[1.0, 10_000.0] = STALL_LIMIT_MS
    """The spindle drive [ms]."""
    actuator: Real[1.0, 10_000.0] = STALL_LIMIT_MS
    """The force actuator [ms]."""


@schema("watchdog")
class WatchdogLimits:
    """``[watchdog]``: the stall limits.

    The age counts from the sending of the command the readback answers, so it grows alike when
    the device, the link or the controller's own loop stalls.
    """

    stall_limit_ms: StallLimits = StallLimits()
    """Stall limit per device [ms]."""


@schema("")
class HardwareLimits:
    """Every limit the supervisor and the watchdog enforce: the tables of ``limits.toml``.

    Force, spindle and workspace come from the cell's set-point limits (``controllers.safety``,
    the values the episode's loops enforce): by default they are equal to them, and a limits
    file may only narrow them (a wider value is refused, naming the key and the cell's range).
    Joint limits, retract, stall limits and safe-stop settings are the boundary's own.
    """

    format_version: Count[1, 1] = 1
    """Version of the file format (a file must give it)."""
    force: ForceLimits = ForceLimits()
    """Force set-points."""
    spindle: SpindleLimits = SpindleLimits()
    """Spindle set-points."""
    joints: JointLimits = JointLimits()
    """Joint positions and speeds."""
    workspace: WorkspaceLimits = WorkspaceLimits()
    """Tool position."""
    safe_stop: SafeStopSettings = SafeStopSettings()
    """The coordinated stop."""
    watchdog: WatchdogLimits = WatchdogLimits()
    """Stall limits."""

    def with_values(self, table: str, **values) -> "HardwareLimits":
        """A copy with keys of one table changed, checked as a file's are.

        Example: ``limits.with_values("safe_stop", timeout_s=1.0)``.
        """
        return dataclasses.replace(self, **{table: dataclasses.replace(getattr(self, table), **values)})

    def stall_limit_s(self, device: str) -> float:
        """The stall limit of ``device`` [s]."""
        if device not in DEVICES:
            raise unknown_name("device with a stall limit", device, DEVICES)
        return 1e-3 * getattr(self.watchdog.stall_limit_ms, device)

    def check_against(self, period_s: float, comm_timeouts_s: dict[str, float], source: str = "limits") -> None:
        """Refuse stall limits the run cannot keep or that would fire after the devices' own.

        Args:
            period_s: Control period [s]: a readback is one period old at best, so a limit
                must be at least two periods.
            comm_timeouts_s: Communication timeout of each Modbus drive [s] (its register
                map): the stall limit must be shorter, so the coordinated stop begins first.
            source: Where the limits came from, for the message.
        """
        for d in DEVICES:
            ms = getattr(self.watchdog.stall_limit_ms, d)
            key = f"{source}: watchdog.stall_limit_ms.{d} = {ms:g} ms"
            if ms < 2e3 * period_s:
                raise ConfigError(
                    f"{key} is below two control periods ({2e3 * period_s:g} ms at {1 / period_s:g} Hz); "
                    f"allowed: at least {2e3 * period_s:g} ms"
                )
            t = comm_timeouts_s.get(d)
            if t is not None and ms >= 1e3 * t:
                raise ConfigError(
                    f"{key} must be below the {d}'s own communication timeout ({1e3 * t:g} ms in the register "
                    f"file), so that the cell's stop begins first; allowed: below {1e3 * t:g} ms"
                )


def load_limits(path: str | Path | None = None) -> HardwareLimits:
    """Load the limits from TOML (``assets/hil/limits.toml`` when None).

    Values the file leaves out are the cell's (``controllers.safety``) or the boundary's
    defaults; values it gives may narrow the cell's limits, never widen them.

    Returns:
        The validated limits; errors name the file, the table and key, the value and what is
        allowed (an unknown table or key names the closest valid one).
    """
    p = Path(path) if path is not None else DEFAULT_LIMITS
    source = f"limits file {str(p)!r}"
    data = read_toml(p, "limits")
    limits = validate(HardwareLimits, data, source)
    if "format_version" not in data:  # the one key a file must give
        raise ConfigError(f"{source}: format_version: missing; allowed: 1")
    return limits


__all__ = [
    "CELL",
    "DEFAULT_LIMITS",
    "DEVICES",
    "STALL_LIMIT_MS",
    "ForceLimits",
    "HardwareLimits",
    "JointLimits",
    "SafeStopSettings",
    "SpindleLimits",
    "StallLimits",
    "WatchdogLimits",
    "WorkspaceLimits",
    "load_limits",
]
