"""Watchdog over the devices' readback, and the safe stop it triggers."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from cell.hardware.interface import joint_names
from cell.hardware.limits import SafetyLimits

TRIPPING = ("stall", "fault", "comm_lost")


class WatchdogEvent(NamedTuple):
    """One watchdog observation.

    Attributes:
        cycle: Control cycle index.
        t_s: Cycle time [s] (monotonic).
        device: ``arm``, ``spindle`` or ``actuator``.
        kind: ``late``, ``recovered``, ``stall``, ``fault`` or ``comm_lost``.
        missed_cycles: Consecutive cycles without fresh readback so far.
        detail: Words.
    """

    cycle: int
    t_s: float
    device: str
    kind: str
    missed_cycles: int
    detail: str


class Watchdog:
    """Counts cycles without fresh readback per device and trips on stall or fault.

    The watchdog looks at each device's ``fresh``, ``fault`` and ``connected`` state
    interfaces every cycle. A device whose readback is missing is ``late``; missing for more
    than ``stall_cycles`` cycles (3 by default) is a ``stall``; a fault bit is ``fault``; a
    dropped link is ``comm_lost``. The last three trip the safe stop: feed hold (the
    trajectory stops advancing), force set-point to zero with the actuator disabled,
    spindle ramp-down (speed 0, the drive ramps at its own limit, disabled once stopped),
    and a retract of the tool along the surface normal at the retract speed.
    """

    def __init__(self, devices: tuple[str, ...], stall_cycles: int = 3):
        """Build the watchdog.

        Args:
            devices: Component names to watch.
            stall_cycles: More missed cycles than this trip the safe stop.
        """
        self.devices, self.stall_cycles = devices, stall_cycles
        self.missed = dict.fromkeys(devices, 0)
        self._active = dict.fromkeys(devices, "")
        self._keys = [(d, f"{d}/fresh", f"{d}/connected", f"{d}/fault", f"{d}/status") for d in devices]
        self.events: list[WatchdogEvent] = []
        self.trip: WatchdogEvent | None = None

    def update(self, state: Mapping[str, float], cycle: int, t_s: float) -> WatchdogEvent | None:
        """Check one cycle's readback; return the tripping event the first time it trips.

        Args:
            state: The state map just read.
            cycle: Control cycle index.
            t_s: Cycle time [s].
        """
        new_trip = None
        get, missed, active = state.get, self.missed, self._active
        for d, fresh, connected, fault, status in self._keys:
            if get(fresh, 0.0) >= 0.5:
                if missed[d]:
                    self._log(cycle, t_s, d, "recovered", missed[d], "readback resumed")
                missed[d] = 0
            else:
                missed[d] += 1
                if missed[d] == 1:
                    self._log(cycle, t_s, d, "late", 1, "no fresh readback this cycle")
            kind, detail = "", ""
            if get(connected, 0.0) < 0.5:
                kind, detail = "comm_lost", "link to the device is down"
            elif get(fault, 0.0) >= 0.5:
                word = int(get(status, 0.0))
                kind, detail = "fault", f"device reports a fault (status word {word:#06x})"
            elif missed[d] > self.stall_cycles:
                kind, detail = "stall", f"no fresh readback for {missed[d]} cycles"
            if kind and active[d] != kind:
                ev = self._log(cycle, t_s, d, kind, missed[d], detail)
                if self.trip is None:
                    self.trip = new_trip = ev
            active[d] = kind
        return new_trip

    def _log(self, cycle, t_s, device, kind, missed, detail) -> WatchdogEvent:
        ev = WatchdogEvent(cycle, t_s, device, kind, missed, detail)
        self.events.append(ev)
        return ev


class SafeStop:
    """Commands of the safe stop, cycle by cycle, until the cell is at rest."""

    def __init__(
        self,
        limits: SafetyLimits,
        retract: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
        period_s: float,
    ):
        """Build the safe-stop sequencer.

        Args:
            limits: Retract distance and speed, spindle stop threshold, timeout.
            retract: ``retract(q [rad], normal (3,), distance [m]) -> q_target [rad]``.
            period_s: Control period [s].
        """
        self.limits, self.retract, self.period_s = limits, retract, period_s
        self._q_names = [f"arm/{j}/position" for j in joint_names()]
        self._qd_names = [f"arm/{j}/velocity" for j in joint_names()]
        self.started_t: float | None = None
        self.q_target: np.ndarray | None = None
        self.q_ref: np.ndarray | None = None
        self.done_t: float | None = None
        self.retract_error = ""

    def start(self, q_ref: np.ndarray, q_meas: np.ndarray, normal, t_s: float) -> None:
        """Begin the stop from the last sent reference ``q_ref`` [rad] at ``t_s`` [s]."""
        self.started_t = t_s
        self.q_ref = np.array(q_ref, dtype=float)
        try:
            self.q_target = self.retract(np.asarray(q_meas, float), normal, self.limits.retract_m)
        except Exception as exc:  # an unreachable retract must not stop the stop: hold instead
            self.retract_error = f"retract not solvable, holding: {exc}"
            self.q_target = self.q_ref.copy()
        dist = float(np.max(np.abs(self.q_target - self.q_ref)))
        duration = max(self.limits.retract_m / self.limits.retract_speed_m_s, self.period_s)
        self._step = max(dist / (duration / self.period_s), 1e-9)

    def command(self, state: Mapping[str, float], t_s: float) -> dict[str, float]:
        """Return this cycle's safe-stop command (to go through the supervisor)."""
        delta = self.q_target - self.q_ref
        self.q_ref = self.q_ref + np.clip(delta, -self._step, self._step)
        spindle_moving = (
            state.get("spindle/connected", 0.0) >= 0.5
            and abs(state.get("spindle/speed", 0.0)) > self.limits.spindle_stopped_rpm
        )
        cmd = {
            "arm/enable": 1.0,
            "spindle/enable": 1.0 if spindle_moving else 0.0,
            "spindle/speed": 0.0,
            "actuator/enable": 0.0,
            "actuator/force": 0.0,
        }
        for i in range(6):
            cmd[self._q_names[i]] = float(self.q_ref[i])
            cmd[self._qd_names[i]] = 0.0
        retracted = bool(np.all(np.abs(self.q_target - self.q_ref) < 1e-9))
        timeout = t_s - self.started_t >= self.limits.safe_stop_timeout_s
        if self.done_t is None and ((retracted and not spindle_moving) or timeout):
            self.done_t = t_s
        return cmd

    @property
    def done(self) -> bool:
        """True once the arm reached the retract pose and the spindle stopped (or timeout)."""
        return self.done_t is not None
