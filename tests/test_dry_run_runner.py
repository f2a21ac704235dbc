"""The dry-run loop on a virtual clock: host and device stalls, Ctrl-C, rejected commands, limits refused."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from cell.dry_run.kinematics import DHArm
from cell.dry_run.log import PHASES, read_log
from cell.dry_run.runner import DryRunConfig, run_dry_run
from cell.dry_run.stack import default_trajectory, supervised
from cell.dry_run.trajectory import StandoffTrajectory
from cell.dry_run.twin_backend import TwinBackend
from cell.hardware.interface import HardwareBackend
from cell.hardware.limits import StallLimits, load_limits
from models.errors import ConfigError

PERIOD = 0.002
ARM = DHArm()


class VirtualClock:
    """Time that passes only when the loop sleeps, plus one injected stop of the whole process."""

    def __init__(self, t0=100.0, stop_at_s=None, stop_s=0.0, signal_at_s=None, signum=signal.SIGINT):
        self.t, self.t0 = t0, t0
        self.stop_at, self.stop_s, self.signal_at, self.signum = stop_at_s, stop_s, signal_at_s, signum

    def monotonic(self) -> float:
        return self.t

    def sleep(self, dt_s: float) -> None:
        self.t += max(0.0, dt_s)
        if self.stop_at is not None and self.t - self.t0 >= self.stop_at:
            self.t += self.stop_s  # the VM (or SIGSTOP) held the process: the loop wakes late
            self.stop_at = None
        if self.signal_at is not None and self.t - self.t0 >= self.signal_at:
            self.signal_at = None
            os.kill(os.getpid(), self.signum)


class StallingDevice(HardwareBackend):
    """The twin, except that from ``at_s`` on ``device``'s readback stops coming (not fresh)."""

    def __init__(self, inner: TwinBackend, device: str, at_s: float):
        self.inner, self.device, self.at_s = inner, device, at_s
        self.name = inner.name
        self.frozen: dict[str, float] = {}

    def state_interfaces(self):
        return self.inner.state_interfaces()

    def command_interfaces(self):
        return self.inner.command_interfaces()

    def read(self, state, now_s):
        self.inner.read(state, now_s)
        if now_s >= self.at_s:
            state[f"{self.device}/fresh"] = 0.0
            state[f"{self.device}/answered_at"] = self.frozen.setdefault("t", state[f"{self.device}/answered_at"])

    def write(self, command, now_s):
        self.inner.write(command, now_s)


def _run(tmp_path, clock, backend=None, duration_s=1.0, traj=None):
    limits = load_limits().with_values("safe_stop", timeout_s=1.0)
    traj = traj or default_trajectory(duration_s, PERIOD, arm=ARM)
    hw = supervised(backend or TwinBackend(now_s=clock.t), limits, PERIOD, ARM)
    report = run_dry_run(hw, traj, limits, tmp_path / "log.h5", DryRunConfig(finish_timeout_s=1.0), ARM, clock=clock)
    return limits, report


def test_a_device_stall_while_the_loop_runs_on_time_starts_the_safe_stop_within_the_limit(tmp_path):
    clock = VirtualClock()
    stall_at = clock.t + 0.8
    limits, report = _run(tmp_path, clock, StallingDevice(TwinBackend(now_s=clock.t), "spindle", stall_at))
    assert report.status == "safe_stop", report.summary()
    trip = report.safe_stop["trigger"]
    assert (trip["device"], trip["kind"], trip["cause"]) == ("spindle", "stall", "device")
    # the last fresh readback answered the command sent one period before the stall began
    limit = limits.stall_limit_s("spindle")
    assert limit < trip["t_s"] - (stall_at - PERIOD) <= limit + PERIOD
    assert report.safe_stop["started_t_s"] == trip["t_s"]
    assert report.stalls["device_stalls"] == 1 and report.stalls["host_stalls"] == 0
    assert "spindle stall (device stall): readback" in report.summary()


def test_a_loop_that_wakes_later_than_the_limit_is_a_host_stall_and_starts_the_safe_stop(tmp_path):
    clock = VirtualClock(stop_at_s=0.9, stop_s=0.150)
    _, report = _run(tmp_path, clock)
    assert report.status == "safe_stop", report.summary()
    trip = report.safe_stop["trigger"]
    assert (trip["kind"], trip["cause"]) == ("stall", "host")
    assert trip["age_s"] == pytest.approx(0.150 + PERIOD, abs=1e-6)
    assert report.stalls["host_stalls"] == 1 and report.stalls["device_stalls"] == 0
    assert report.wake_latency_s["max"] == pytest.approx(0.150, abs=1e-6)


def test_a_host_stall_shorter_than_the_limit_is_counted_and_the_run_completes(tmp_path):
    clock = VirtualClock(stop_at_s=0.9, stop_s=0.040)
    _, report = _run(tmp_path, clock)
    assert report.status == "completed", report.summary()
    st = report.stalls
    assert (st["host_stalls"], st["device_stalls"]) == (1, 0)
    assert st["worst_host_ms"] == pytest.approx(42.0, abs=1e-3)  # the stop plus one period
    assert all(d["host"] == 1 and d["device"] == 0 for d in st["by_device"].values())
    assert report.deadline_misses == 1 and report.skipped_ticks == 20


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_runs_the_safe_stop_retracts_ramps_the_spindle_down_and_zeroes_the_force(tmp_path, signum):
    clock = VirtualClock(signal_at_s=1.0, signum=signum)
    before = signal.getsignal(signum)
    limits, report = _run(tmp_path, clock, duration_s=2.0)
    assert signal.getsignal(signum) is before  # the run's handler is gone again
    assert report.status == "interrupted", report.summary()
    assert report.safe_stop["trigger"]["kind"] == "interrupted"
    assert report.safe_stop["trigger"]["detail"].startswith(signal.Signals(signum).name)
    assert report.safe_stop["done_t_s"] is not None  # the whole stop ran
    log = read_log(tmp_path / "log.h5")
    stopping = log["cycles"]["phase"] == PHASES["safe_stop"]
    sent = dict(zip(log["command_names"], log["sent"][stopping].T))
    assert np.all(sent["actuator/force"] == 0.0) and np.all(sent["actuator/enable"] == 0.0)
    assert np.all(sent["spindle/speed"] == 0.0) and sent["spindle/enable"][0] == 1.0 and sent["spindle/enable"][-1] == 0
    state = dict(zip(log["state_names"], log["state"][stopping].T))
    assert state["spindle/speed"][-1] <= limits.safe_stop.spindle_stopped_rpm  # ramped down before the end
    q = np.column_stack([sent[f"arm/joint_{k}/position"] for k in range(1, 7)])
    moved = ARM.tool_position(q[-1]) - ARM.tool_position(q[0])
    normal = default_trajectory(2.0, PERIOD, arm=ARM).normal[0]
    assert moved @ normal == pytest.approx(limits.safe_stop.retract_m, abs=2e-3)  # retracted along the normal


def test_a_stall_limit_under_two_periods_is_refused_before_the_run(tmp_path):
    limits = load_limits().with_values("watchdog", stall_limit_ms=StallLimits(arm=3.0))
    traj = default_trajectory(0.2, PERIOD, arm=ARM)
    hw = supervised(TwinBackend(), limits, PERIOD, ARM)
    with pytest.raises(
        ConfigError, match=r"stall_limit_ms\.arm = 3 ms is below two control periods \(4 ms at 500 Hz\)"
    ):
        run_dry_run(hw, traj, limits, tmp_path / "log.h5", arm=ARM)


def test_a_run_with_rejected_commands_does_not_call_itself_completed_and_counts_them(tmp_path):
    base = default_trajectory(0.6, PERIOD, arm=ARM)
    force = np.where(np.arange(len(base)) % 2 == 0, 5.0, 90.0)  # every other below the minimum, the rest above
    traj = StandoffTrajectory(PERIOD, base.q, base.normal, force, base.spindle_rpm)
    _, report = _run(tmp_path, VirtualClock(), traj=traj)
    assert report.status == "completed_with_rejections", report.summary()
    counts = report.supervisor_counts
    n = len(traj)
    assert counts["by_interface"]["actuator/force"] == {"clamp": n // 2, "reject": n - n // 2}
    assert (counts["clamp"], counts["reject"]) == (n // 2, n - n // 2)
    assert f"supervisor: {n // 2} commands clamped, {n - n // 2} rejected" in report.summary()
