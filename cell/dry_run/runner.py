"""The dry run: a wall-clock paced control loop driving a standoff trajectory through the boundary."""

from __future__ import annotations

import gc
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from cell.dry_run.controller_kinematics import make_kinematics
from cell.dry_run.kinematics import ToolKinematics, retract_target
from cell.dry_run.log import PHASES, HilLog
from cell.dry_run.report import DryRunReport, build_report
from cell.dry_run.trajectory import StandoffTrajectory, approach
from cell.hardware.interface import HardwareInterface
from cell.hardware.limits import HardwareLimits
from cell.hardware.specs import joint_names
from cell.hardware.watchdog import SafeStop, Watchdog
from models.errors import ConfigError, HardwareError, check_range
from models.interrupts import InterruptRequest

Q_NAMES = [f"arm/{j}/position" for j in joint_names()]
QD_NAMES = [f"arm/{j}/velocity" for j in joint_names()]
PROCESS_OFF = {"spindle/enable": 0.0, "spindle/speed": 0.0, "actuator/enable": 0.0, "actuator/force": 0.0}
"""Spindle and actuator commands with both off."""


@dataclass(frozen=True)
class DryRunConfig:
    """Loop settings.

    Attributes:
        rate_hz: Control rate [Hz].
        handshake_timeout_s: Longest wait for every device's first readback [s].
        finish_timeout_s: Longest wait for the spindle to stop at the end [s].
        switch_interval_s: Python thread switch interval during the loop [s] (lets the
            loop take the GIL back from the I/O threads quickly).
        rt_priority: 1-99 runs the loop thread under SCHED_FIFO at this priority for the run
            (as a real controller would, e.g. ros2_control's control thread); 0 keeps the
            normal scheduler. Refused by the OS without the privilege: the run goes on
            normally and the report says so.
    """

    rate_hz: float = 500.0
    handshake_timeout_s: float = 3.0
    finish_timeout_s: float = 3.0
    switch_interval_s: float = 2e-4
    rt_priority: int = 0

    def __post_init__(self) -> None:
        check_range("dry_run.rate_hz", self.rate_hz, 1.0, 5000.0, "Hz")
        check_range("dry_run.handshake_timeout_s", self.handshake_timeout_s, 0.01, 60.0, "s")
        check_range("dry_run.finish_timeout_s", self.finish_timeout_s, 0.0, 60.0, "s")
        check_range("dry_run.rt_priority", self.rt_priority, 0, 99)


class Clock(Protocol):
    """The loop's time source: a monotonic clock and a sleep (a virtual one makes runs exact)."""

    def monotonic(self) -> float:
        """Monotonic time [s]."""
        ...

    def sleep(self, dt_s: float) -> None:
        """Sleep ``dt_s`` [s]."""
        ...


class SystemClock:
    """``time.monotonic`` and ``time.sleep``."""

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep(self, dt_s: float) -> None:
        time.sleep(dt_s)


def _enter_realtime(priority: int) -> tuple[str, object]:
    """Switch the calling thread to SCHED_FIFO; return (description, previous policy)."""
    if priority == 0 or not hasattr(os, "sched_setscheduler"):
        return "normal", None
    previous = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as exc:
        return f"normal (SCHED_FIFO {priority} refused: {exc})", None
    return f"SCHED_FIFO {priority}", previous


def _leave_realtime(previous) -> None:
    if previous is not None:
        os.sched_setscheduler(0, previous[0], previous[1])


def _qvec(state) -> np.ndarray:
    return np.fromiter((state[n] for n in Q_NAMES), float, 6)


def _arm_cmd(q, qd, enable: float) -> dict[str, float]:
    """Arm command map from joint references ``q`` [rad] and feed-forward ``qd`` [rad/s] (lists)."""
    cmd = dict(zip(Q_NAMES, q))
    cmd.update(zip(QD_NAMES, qd))
    cmd["arm/enable"] = enable
    return cmd


def _rows(a: np.ndarray) -> list:
    """Rows of ``a`` as Python floats: per-cycle reads then cost no numpy call."""
    return np.asarray(a, dtype=float).tolist()


def run_dry_run(
    hw: HardwareInterface,
    traj: StandoffTrajectory,
    limits: HardwareLimits,
    log_path: str | Path,
    config: DryRunConfig | None = None,
    arm: ToolKinematics | None = None,
    progress: Callable[[float, str], None] | None = None,
    clock: Clock | None = None,
) -> DryRunReport:
    """Run the trajectory at the control rate against ``hw`` and write the log.

    Phases per cycle (logged as codes, see ``log.PHASES``): ``handshake`` (everything
    disabled until every device has answered once), ``approach`` (joint move to the first
    reference, spindle and actuator off), ``run`` (the trajectory with its force and spindle
    set-points), ``finish`` (hold, spindle ramp-down, force zero) and, when the watchdog trips
    or the operator interrupts (SIGINT, SIGTERM), ``safe_stop``. The loop sleeps to each
    deadline (no busy wait), so it leaves the CPU to the I/O threads and the emulators; a cycle
    whose work ends after its deadline is a miss and the next deadlines are re-based (missed
    ticks are skipped, never bunched). Every cycle it logs its wake-up latency (start minus
    the deadline it slept to); the watchdog tells host stalls from device stalls by the loop's
    own lateness against the devices' lag behind its commands.

    Args:
        hw: The boundary (backends connected, supervisor attached).
        traj: Joint references at the control period, with force and spindle set-points.
        limits: Hardware limits (stall limits and the safe stop).
        log_path: HDF5 log to write (atomically, also when the run fails or is interrupted).
        config: Loop settings.
        arm: Kinematics for the safe stop's retract; the controller's model when None.
        progress: Called about once a second with (fraction done, phase).
        clock: Time source; the system's when None.

    Returns:
        The report (also stored as the log's ``report`` attribute); its status is
        ``completed``, ``completed_with_rejections`` (the supervisor rejected a command),
        ``safe_stop`` (the watchdog stopped the cell) or ``interrupted`` (the operator did).
    """
    config = config or DryRunConfig()
    arm = arm or make_kinematics()
    clock = clock or SystemClock()
    period = 1.0 / config.rate_hz
    if abs(traj.dt_s - period) > 1e-9:
        raise ConfigError(f"trajectory dt_s = {traj.dt_s:g} s must equal the period {period:g} s")
    devices = tuple(s.name[: -len("/fresh")] for s in hw.state_specs if s.name.endswith("/fresh"))
    limits.check_against(period, {})
    wd = Watchdog(devices, {d: limits.stall_limit_s(d) for d in devices}, period)
    stop = SafeStop(limits, lambda q, n, d: retract_target(arm, q, n, d), period)
    log = HilLog(hw.state_specs, hw.command_specs, capacity=len(traj) + 4096)
    phase, idx, path_q, seen = "handshake", 0, None, set()
    finish_t = 0.0
    misses = skipped = 0
    status, error = "running", ""
    # the trajectory as per-cycle Python floats, converted once (feed-forward: forward difference)
    q_rows = _rows(traj.q)
    qd_rows = _rows(np.vstack([np.diff(traj.q, axis=0) / period, np.zeros((1, 6))]))
    rpm_rows, force_rows = _rows(traj.spindle_rpm), _rows(traj.force_n)
    zeros, n_traj = [0.0] * 6, len(traj)
    fresh_names = [f"{d}/fresh" for d in devices]
    sent: dict[str, float] = {}
    old_switch = sys.getswitchinterval()
    sys.setswitchinterval(config.switch_interval_s)
    # The cyclic garbage collector is paused for the loop: its passes stop the loop for
    # milliseconds (a full one over the heap for tens of them), while the loop's per-cycle
    # objects (command maps, floats) hold no cycles and are freed by reference counting.
    # What exists now is frozen out of later passes; the collector resumes after the loop.
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    scheduling, previous_policy = _enter_realtime(config.rt_priority)
    now_of, sleep = clock.monotonic, clock.sleep
    operator = InterruptRequest(second_raises=False)  # the loop runs the safe stop at a signal
    t0 = now_of()
    next_t, next_progress, cycle = t0, t0 + 1.0, 0
    try:
        with operator:
            while True:
                now = now_of()
                if now < next_t:
                    sleep(next_t - now)
                start = now_of()
                wake = start - next_t
                state = hw.read(start)
                armed = phase != "handshake"
                trip = wd.update(state, cycle, start, armed)
                if operator.requested and phase != "safe_stop":
                    trip = wd.interrupt(cycle, start, operator.requested) or trip
                    if not armed:  # nothing moved yet: stop here, all disabled
                        status = "interrupted"
                if phase == "handshake" and status == "running":
                    seen.update(d for d, f in zip(devices, fresh_names) if state[f] >= 0.5)
                    if len(seen) == len(devices):
                        phase, idx = "approach", 0
                        path_q = _rows(approach(_qvec(state), traj.q[0], period, limits.joints.velocity_max_rad_s))
                    elif start - t0 > config.handshake_timeout_s:
                        missing = ", ".join(d for d in devices if d not in seen)
                        raise HardwareError(
                            f"no readback from {missing} within {config.handshake_timeout_s:g} s of the start"
                        )
                elif trip is not None and armed and phase != "safe_stop":
                    phase = "safe_stop"
                    q_last = np.array([sent[n] for n in Q_NAMES])  # the last reference sent
                    stop.start(q_last, _qvec(state), traj.normal[min(idx, n_traj - 1)], start)
                cycle_phase = phase
                if phase == "run":
                    cmd = _arm_cmd(q_rows[idx], qd_rows[idx], 1.0)
                    cmd["spindle/enable"] = 1.0
                    cmd["spindle/speed"] = rpm_rows[idx]
                    cmd["actuator/enable"] = 1.0
                    cmd["actuator/force"] = force_rows[idx]
                    idx += 1
                    if idx == n_traj:
                        phase, finish_t = "finish", start
                elif phase == "handshake":
                    cmd = _arm_cmd(zeros, zeros, 0.0) | PROCESS_OFF
                elif phase == "approach":
                    cmd = _arm_cmd(path_q[idx], zeros, 1.0) | PROCESS_OFF
                    idx += 1
                    if idx == len(path_q):
                        phase, idx = "run", 0
                elif phase == "finish":
                    spinning = abs(state["spindle/speed"]) > limits.safe_stop.spindle_stopped_rpm
                    cmd = _arm_cmd(q_rows[-1], zeros, 1.0) | PROCESS_OFF
                    cmd["spindle/enable"] = 1.0 if spinning else 0.0  # the drive ramps down while enabled
                    if not spinning or start - finish_t > config.finish_timeout_s:
                        status = "completed"
                else:
                    cmd = stop.command(state, start)
                    if stop.done:
                        status = "interrupted" if wd.trip.kind == "interrupted" else "safe_stop"
                sent = hw.check(cmd, cycle, start)
                log.append(start - t0, start, wake, PHASES[cycle_phase], state, cmd, sent)
                hw.send(sent, start)  # last: it wakes the I/O threads
                end = now_of()
                log.set_work(end - start)
                next_t += period
                if end > next_t:
                    misses += 1
                    while next_t < end:
                        next_t += period
                        skipped += 1
                if progress is not None and end >= next_progress:
                    next_progress += 1.0
                    done = {"handshake": 0.0, "approach": 0.0, "run": idx / n_traj}.get(phase, 1.0)
                    progress(done, phase)
                if status != "running":
                    break
                cycle += 1
    except BaseException as exc:
        status, error = "error", f"{type(exc).__name__}: {exc}"
        raise
    finally:
        if gc_was_enabled:
            gc.enable()
        gc.unfreeze()
        sys.setswitchinterval(old_switch)
        _leave_realtime(previous_policy)
        events = getattr(hw.supervisor, "events", [])
        if status == "completed" and any(e.action == "reject" for e in events):
            status = "completed_with_rejections"
        report = build_report(
            log, period, status, error, misses, skipped, events, wd, stop, arm, Path(log_path), scheduling, traj.meta
        )
        log.save(log_path, report.event_rows(), {"report": report.to_json()})
    return report
