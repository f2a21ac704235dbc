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
            loop was late for the part of the age that matters (without it the readback would
            not have been late or over the limit), else ``device``; ``""`` for the others.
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
    when the device stops answering and when the controller's own loop stops running.
    To tell the two apart the loop hands in its own lateness every cycle (how much later than
    one period after the previous cycle it started); the lateness summed since that command
    was sent is the host's share of the age, the rest the device's.

    A readback older than ``late_s`` starts a ``late`` episode, closed by ``recovered`` with
    its worst age; each is classed ``host`` or ``device`` by whether the device's share alone
    exceeded ``late_s``. A readback older than the device's stall limit is a ``stall``
    (``host`` when the device's share alone stays within the limit), a fault bit is
    ``fault``, a dropped link ``comm_lost``; these trip the safe stop (``SafeStop``).
    """

    def __init__(self, devices: tuple[str, ...], stall_limit_s: Mapping[str, float], late_s: float):
        """Build the watchdog.

        Args:
            devices: Component names to watch.
            stall_limit_s: Readback age that trips the safe stop, per device [s].
            late_s: Readback age from which a readback counts as late [s] (1.5 control periods:
                one readback that did not come).
        """
        self.devices, self.late_s = devices, late_s
        self.limit_s = {d: float(stall_limit_s[d]) for d in devices}
        self.events: list[WatchdogEvent] = []
        self.trip: WatchdogEvent | None = None
        self.host_late_s = 0.0
        """The loop's lateness summed over the run so far [s]."""
        self._host_at: dict[float, float] = {}  # cycle start -> host_late_s up to that cycle
        self._ref = dict.fromkeys(devices)  # device -> (answered_at, host_late_s then) of its newest fresh readback
        self._episode = dict.fromkeys(devices)  # device -> [worst age, device share at worst, first cycle]
        self._active = dict.fromkeys(devices, "")
        self._keys = [
            (d, f"{d}/fresh", f"{d}/answered_at", f"{d}/connected", f"{d}/fault", f"{d}/status") for d in devices
        ]

    def age_s(self, device: str, t_s: float) -> float:
        """Age of ``device``'s newest fresh readback at ``t_s`` [s] (inf before the first)."""
        ref = self._ref[device]
        return float("inf") if ref is None else t_s - ref[0]

    def update(
        self, state: Mapping[str, float], cycle: int, t_s: float, lateness_s: float = 0.0, armed: bool = True
    ) -> WatchdogEvent | None:
        """Check one cycle's readback; return the tripping event the first time it trips.

        Args:
            state: The state map just read.
            cycle: Control cycle index.
            t_s: Cycle start time [s].
            lateness_s: How much later this cycle started than one period after the previous
                one [s] (>= 0): the loop's own delay.
            armed: False while the devices are still being waited for (the handshake): ages
                are tracked, nothing is logged and nothing trips.
        """
        host_before = self.host_late_s
        self.host_late_s += max(0.0, lateness_s)
        host_at = self._host_at
        host_at[t_s] = self.host_late_s  # a command sent this cycle: later lateness counts against its answer
        if len(host_at) > 32:
            del host_at[next(iter(host_at))]
        new_trip = None
        get, ref, episode, active = state.get, self._ref, self._episode, self._active
        for d, fresh, answered, connected, fault, status in self._keys:
            if get(fresh, 0.0) >= 0.5:
                sent = get(answered, float("nan"))
                if sent == sent:  # not NaN: the readback answers a command
                    ref[d] = (sent, host_at.get(sent, host_before))
            if ref[d] is None or not armed:
                continue
            sent, host_then = ref[d]
            age = t_s - sent
            host_share = self.host_late_s - host_then
            own = age - host_share  # what the device and the link alone account for
            ep = episode[d]
            if age > self.late_s:
                if ep is None:
                    episode[d] = ep = [age, own, cycle]
                    self._log(
                        cycle, t_s, d, "late", age, self._cause(own, self.late_s), "readback older than 1.5 periods"
                    )
                elif age > ep[0]:
                    ep[0], ep[1] = age, own
            elif ep is not None:
                episode[d] = None
                self._log(cycle, t_s, d, "recovered", ep[0], self._cause(ep[1], self.late_s), "readback fresh again")
            kind, detail, cause = "", "", ""
            if get(connected, 0.0) < 0.5:
                kind, detail = "comm_lost", "link to the device is down"
            elif get(fault, 0.0) >= 0.5:
                word = int(get(status, 0.0))
                kind, detail = "fault", f"device reports a fault (status word {word:#06x})"
            elif age > self.limit_s[d]:
                cause = self._cause(own, self.limit_s[d])
                kind = "stall"
                detail = (
                    f"readback {1e3 * age:.1f} ms old, over the {1e3 * self.limit_s[d]:g} ms limit "
                    f"({1e3 * host_share:.1f} ms of it the loop itself was late)"
                )
            if kind and active[d] != kind:
                ev = self._log(cycle, t_s, d, kind, age, cause, detail)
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
        out = {}
        for d, ep in self._episode.items():
            if ep is not None:
                out[d] = (ep[0], self._cause(ep[1], self.late_s), ep[2])
        return out

    @staticmethod
    def _cause(own_s: float, limit_s: float) -> str:
        return DEVICE if own_s > limit_s else HOST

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
        """Return this cycle's safe-stop command (to go through the supervisor).

        Feed hold (the trajectory no longer advances), the retract along the surface normal at
        the retract speed, force set-point zero with the actuator disabled, spindle speed zero
        with the drive enabled until it has ramped below ``spindle_stopped_rpm``.
        """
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
