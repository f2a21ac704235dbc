"""Watchdog over the devices' readback age, with host and device stalls told apart, and the safe stop."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from cell.hardware.limits import HardwareLimits
from cell.hardware.specs import joint_names

TRIPPING = ("stall", "fault", "comm_lost", "interrupted")
HOST, DEVICE = "host", "device"


class WatchdogEvent(NamedTuple):
    """One watchdog observation.

    Attributes:
        cycle: Control cycle index.
        t_s: Cycle time [s] (monotonic).
        device: ``arm``, ``spindle``, ``actuator`` (or ``host`` for an interruption).
        kind: ``late``, ``recovered``, ``stall``, ``fault``, ``comm_lost`` or ``interrupted``.
        age_s: Age of the device's newest fresh readback at this cycle [s] (the worst age of
            the episode for ``recovered``).
        cause: For ``late``, ``recovered`` and ``stall``: ``host`` when the controller's own
            loop was late for the larger part of the age, ``device`` when the device's answers
            lagged behind the loop's commands for it; ``""`` for the others.
        detail: Words.
    """

    cycle: int
    t_s: float
    device: str
    kind: str
    age_s: float
    cause: str
    detail: str


class Watchdog:
    """Tracks each device's readback age and trips the safe stop on a stall, a fault or a lost link.

    Every cycle it reads each device's ``fresh``, ``answered_at``, ``fault`` and ``connected``
    state interfaces. The readback's age is ``t - answered_at`` of the newest fresh readback
    (the command it answers was sent then; the device sampled it later), so it grows alike
    when the device stops answering and when the controller's own loop stops running. The
    age splits in two: the host's share is the loop's own lateness (how much later than one
    period after the previous cycle each cycle started), summed over the cycles since that
    readback came; the device's share is the rest, less the one period of a normal round trip
    (a command sent at one cycle is answered by the next). A stall is a ``host`` stall when the
    host's share is the larger, else a ``device`` stall: a loop stopped for 400 ms finds fresh
    answers to its last commands (all host, and still mostly host in the cycles after, while
    a device that timed out during the stop wakes up again), a device that stops answering
    while the loop runs on time lags by the whole age (all device).

    A readback older than ``late_s`` starts a ``late`` episode, closed by ``recovered`` with
    its worst age and that moment's cause. A readback older than the device's stall limit is
    a ``stall``, a fault bit is ``fault``, a dropped link ``comm_lost``; these trip the safe
    stop (``SafeStop``).
    """

    def __init__(self, devices: tuple[str, ...], stall_limit_s: Mapping[str, float], period_s: float):
        """Build the watchdog.

        Args:
            devices: Component names to watch.
            stall_limit_s: Readback age that trips the safe stop, per device [s].
            period_s: Control period [s]; a readback older than 1.5 periods is late (one
                readback did not come).
        """
        self.devices, self.period_s, self.late_s = devices, period_s, 1.5 * period_s
        self.limit_s = {d: float(stall_limit_s[d]) for d in devices}
        self.events: list[WatchdogEvent] = []
        self.trip: WatchdogEvent | None = None
        self._prev_t: float | None = None
        self._answered = dict.fromkeys(devices, float("nan"))  # device -> answered_at of its newest fresh readback
        self._episode = dict.fromkeys(devices)  # device -> [worst age, cause at worst, first cycle]
        self._host_lag = dict.fromkeys(devices, 0.0)  # device -> the loop's lateness since its newest readback [s]
        self._active = dict.fromkeys(devices, "")
        self._keys = [
            (d, f"{d}/fresh", f"{d}/answered_at", f"{d}/connected", f"{d}/fault", f"{d}/status") for d in devices
        ]

    def update(self, state: Mapping[str, float], cycle: int, t_s: float, armed: bool = True) -> WatchdogEvent | None:
        """Check one cycle's readback; return the tripping event the first time it trips.

        Args:
            state: The state map just read.
            cycle: Control cycle index.
            t_s: Cycle start time [s]; the commands of this cycle are sent stamped with it.
            armed: False while the devices are still being waited for (the handshake): ages
                are tracked, nothing is logged and nothing trips.
        """
        prev = t_s - self.period_s if self._prev_t is None else self._prev_t
        self._prev_t = t_s
        host_late = t_s - prev - self.period_s  # the loop's own lateness this cycle
        new_trip = None
        get, answered, episode, active, lag = state.get, self._answered, self._episode, self._active, self._host_lag
        for d, fresh, answered_at, connected, fault, status in self._keys:
            if get(fresh, 0.0) >= 0.5:
                sent = get(answered_at, float("nan"))
                if sent == sent and sent != answered[d]:  # not NaN: the readback answers a newer command
                    answered[d], lag[d] = sent, 0.0
            lag[d] += max(host_late, 0.0)
            age = t_s - answered[d]
            if not armed or age != age:
                continue
            behind = max(age - self.period_s - lag[d], 0.0)  # one period of age is the normal round trip
            cause = HOST if lag[d] > behind else DEVICE
            ep = episode[d]
            if age > self.late_s:
                if ep is None:
                    episode[d] = ep = [age, cause, cycle]
                    self._log(cycle, t_s, d, "late", age, cause, "readback older than 1.5 periods")
                elif age > ep[0]:
                    ep[0], ep[1] = age, cause
            elif ep is not None:
                episode[d] = None
                self._log(cycle, t_s, d, "recovered", ep[0], ep[1], "readback fresh again")
            kind, detail, why = "", "", ""
            if get(connected, 0.0) < 0.5:
                kind, detail = "comm_lost", "link to the device is down"
            elif get(fault, 0.0) >= 0.5:
                word = int(get(status, 0.0))
                kind, detail = "fault", f"device reports a fault (status word {word:#06x})"
            elif age > self.limit_s[d]:
                kind, why = "stall", cause
                detail = (
                    f"readback {1e3 * age:.1f} ms old, over the {1e3 * self.limit_s[d]:g} ms limit: the loop itself "
                    f"{1e3 * lag[d]:.1f} ms late, the device {1e3 * behind:.1f} ms behind"
                )
            if kind and active[d] != kind:
                ev = self._log(cycle, t_s, d, kind, age, why, detail)
                if self.trip is None:
                    self.trip = new_trip = ev
            active[d] = kind
        return new_trip

    def interrupt(self, cycle: int, t_s: float, signal_name: str) -> WatchdogEvent | None:
        """Record an operator's interruption (SIGINT, SIGTERM) as the trip, if nothing tripped yet."""
        ev = self._log(cycle, t_s, "host", "interrupted", 0.0, "", f"{signal_name}: the operator stopped the run")
        if self.trip is None:
            self.trip = ev
            return ev
        return None

    def open_episodes(self) -> dict[str, tuple[float, str, int]]:
        """The late episodes not yet recovered: device -> (worst age [s], cause, first cycle)."""
        return {d: (ep[0], ep[1], ep[2]) for d, ep in self._episode.items() if ep is not None}

    def _log(self, cycle, t_s, device, kind, age_s, cause, detail) -> WatchdogEvent:
        ev = WatchdogEvent(cycle, t_s, device, kind, float(age_s), cause, detail)
        self.events.append(ev)
        return ev


class SafeStop:
    """Commands of the safe stop, cycle by cycle, until the cell is at rest."""

    def __init__(
        self,
        limits: HardwareLimits,
        retract: Callable[[np.ndarray, np.ndarray, float], np.ndarray],
        period_s: float,
    ):
        """Build the safe-stop sequencer.

        Args:
            limits: Retract distance and speed, spindle stop threshold, timeout.
            retract: ``retract(q [rad], normal (3,), distance [m]) -> q_target [rad]``.
            period_s: Control period [s].
        """
        self.settings, self.retract, self.period_s = limits.safe_stop, retract, period_s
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
            self.q_target = self.retract(np.asarray(q_meas, float), normal, self.settings.retract_m)
        except Exception as exc:  # an unreachable retract must not stop the stop: hold instead
            self.retract_error = f"retract not solvable, holding: {exc}"
            self.q_target = self.q_ref.copy()
        dist = float(np.max(np.abs(self.q_target - self.q_ref)))
        duration = max(self.settings.retract_m / self.settings.retract_speed_m_s, self.period_s)
        self._step = max(dist / (duration / self.period_s), 1e-9)

    def command(self, state: Mapping[str, float], t_s: float) -> dict[str, float]:
        """Return this cycle's safe-stop command (to go through the supervisor).

        Feed hold (the trajectory no longer advances), the retract along the surface normal at
        the retract speed, force set-point zero with the actuator disabled, spindle speed zero
        with the drive enabled until it has ramped below ``spindle_stopped_rpm``.
        """
        delta = self.q_target - self.q_ref
        self.q_ref = self.q_ref + np.clip(delta, -self._step, self._step)
        spindle_moving = (
            state.get("spindle/connected", 0.0) >= 0.5
            and abs(state.get("spindle/speed", 0.0)) > self.settings.spindle_stopped_rpm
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
        timeout = t_s - self.started_t >= self.settings.timeout_s
        if self.done_t is None and ((retracted and not spindle_moving) or timeout):
            self.done_t = t_s
        return cmd

    @property
    def done(self) -> bool:
        """True once the arm reached the retract pose and the spindle stopped (or timeout)."""
        return self.done_t is not None
