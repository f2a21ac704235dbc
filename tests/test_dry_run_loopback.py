"""Dry runs against the device emulators on loopback: completion, safe stop, faults, the wire."""

from __future__ import annotations

import contextlib
import os
import threading
import time

import numpy as np
import pytest

from cell.cli import main as cli_main
from cell.dry_run.emulators.launch import EmulatorSet, spawn_emulator, wait_ready
from cell.dry_run.log import PHASES, read_log
from cell.dry_run.runner import DryRunConfig, run_dry_run
from cell.dry_run.stack import Endpoints, default_trajectory, network_backend, supervised
from cell.dry_run.trajectory import StandoffTrajectory
from cell.hardware.limits import load_limits
from models.errors import HardwareError

PERIOD = 0.002
DEVICES = ("arm", "spindle", "actuator")
# The emulators are real child processes; each test stops them (EmulatorSet is a context
# manager). The tests run under the shipped stall limits (100 ms per device), which a shared,
# busy machine's stops of a few tens of milliseconds stay under; the injected faults exceed
# them by far. The exact age rule is tested in test_hardware.py.


def _limits():
    return load_limits().with_values("safe_stop", timeout_s=1.0)


@contextlib.contextmanager
def cell_on_loopback(limits, transport="inline", emulators=None):
    """Yield (emulators, boundary) with the backends connected to fresh or given emulators."""
    with contextlib.ExitStack() as stack:
        emus = emulators if emulators is not None else stack.enter_context(EmulatorSet())
        ep = Endpoints(*(("127.0.0.1", emus[d].port) for d in DEVICES))
        with network_backend(ep, PERIOD, modbus_transport=transport) as backend:
            yield emus, supervised(backend, limits, PERIOD)


@pytest.fixture(scope="module")
def shared_emulators():
    """One emulator set for the tests that inject no fault (each opens its own session)."""
    with EmulatorSet() as emus:
        yield emus


def _at(delay_s: float, action) -> threading.Timer:
    timer = threading.Timer(delay_s, action)
    timer.start()
    return timer


@pytest.mark.parametrize("transport", ["inline", "thread"])
def test_short_dry_run_completes_with_tracking_errors_reported(tmp_path, transport, shared_emulators):
    limits = _limits()
    traj = default_trajectory(1.0, PERIOD)
    with cell_on_loopback(limits, transport, shared_emulators) as (_, hw):
        report = run_dry_run(hw, traj, limits, tmp_path / "log.h5")
    assert report.status == "completed", report.summary()
    track = report.tracking
    assert 0.0 < track["tool_position_m"]["rms"] < 1e-3  # first-order twin lags the references
    assert track["arm/joint_2/position_rad"]["samples"] > 0.5 * len(traj)
    assert np.isfinite(track["actuator/force_n"]["max_abs"]) and np.isfinite(track["spindle/speed_rpm"]["rms"])
    assert all(np.isfinite(v) for v in report.cycle_time_s.values())
    log = read_log(tmp_path / "log.h5")
    assert log["cycles"]["index"].tolist() == list(range(report.cycles))
    phases = set(log["cycles"]["phase"].tolist())
    assert {PHASES["handshake"], PHASES["run"], PHASES["finish"]} <= phases
    assert (log["cycles"]["phase"] == PHASES["run"]).sum() == len(traj)


def test_killing_the_spindle_emulator_triggers_the_safe_stop_within_100_ms(tmp_path):
    limits = _limits()
    traj = default_trajectory(2.0, PERIOD)
    killed = {}
    with cell_on_loopback(limits) as (emus, hw):

        def kill():
            killed["t"] = time.monotonic()
            emus["spindle"].kill()

        timer = _at(0.8, kill)
        report = run_dry_run(hw, traj, limits, tmp_path / "log.h5")
        timer.join()
    assert report.status == "safe_stop", report.summary()
    trip = report.safe_stop["trigger"]
    assert trip["device"] == "spindle" and trip["kind"] in ("comm_lost", "stall")
    # a trip is stamped with the start of the cycle that saw it, which may begin just before the kill
    assert -0.002 <= trip["t_s"] - killed["t"] < 0.100
    log = read_log(tmp_path / "log.h5")
    n = report.cycles
    assert log["cycles"]["index"].tolist() == list(range(n))  # every cycle, none lost
    t = log["cycles"]["t_mono_s"]
    assert np.all(np.diff(t) > 0) and t[0] < killed["t"] < t[-1]
    stopping = log["cycles"]["phase"] == PHASES["safe_stop"]
    assert np.flatnonzero(stopping)[0] == trip["cycle"]
    sent = dict(zip(log["command_names"], log["sent"][stopping].T))
    assert np.all(sent["actuator/force"] == 0.0) and np.all(sent["spindle/speed"] == 0.0)


@pytest.mark.parametrize(
    ("device", "fault", "kind"),
    [
        ("arm", {"drop_prob": 1.0}, "stall"),
        ("actuator", {"delay_s": 0.5}, "stall"),
        ("spindle", {"stall": True}, "stall"),
        ("spindle", {"fault": True}, "fault"),
    ],
)
def test_injected_faults_raise_watchdog_events_and_stop_the_cell(tmp_path, device, fault, kind):
    limits = _limits()
    traj = default_trajectory(2.0, PERIOD)
    with cell_on_loopback(limits) as (emus, hw):
        t_fault = {}

        def inject():
            t_fault["t"] = time.monotonic()  # the fault may act before the control port's reply returns
            emus[device].faults(**fault)

        timer = _at(0.7, inject)
        report = run_dry_run(hw, traj, limits, tmp_path / "log.h5")
        timer.join()
    events = [e for e in report.watchdog_events if e["device"] == device and e["t_s"] >= t_fault["t"] - 0.01]
    assert kind in [e["kind"] for e in events], report.summary()
    if kind == "stall":
        assert "late" in [e["kind"] for e in events]
    assert report.status == "safe_stop"
    trip = report.safe_stop["trigger"]
    assert trip["device"] == device
    if kind == "stall":  # the loop ran on time: a device stall, caught within the limit (+ a busy machine's slack)
        assert trip["cause"] == "device"
        assert trip["t_s"] - t_fault["t"] < limits.stall_limit_s(device) + 0.05
        assert report.stalls["device_stalls"] >= 1


def test_out_of_range_commands_are_never_sent_on_the_wire(tmp_path, shared_emulators):
    limits = _limits()
    base = default_trajectory(1.0, PERIOD)
    q = base.q.copy()
    q[len(q) // 2 :, 0] += 0.3  # a 0.3 rad jump of joint 1: 150 rad/s in one cycle
    traj = StandoffTrajectory(PERIOD, q, base.normal, np.full(len(q), 120.0), np.full(len(q), 950.0))
    with cell_on_loopback(limits, emulators=shared_emulators) as (emus, hw):
        report = run_dry_run(hw, traj, limits, tmp_path / "log.h5")
        force = emus["actuator"].stats()["setpoints"]["force_setpoint"]
        speed = emus["spindle"].stats()["setpoints"]["speed_setpoint"]
        arm = emus["arm"].stats()
    assert force["max"] <= 65.0 and force["out_of_rated"] == 0 and force["count"] > 100
    assert speed["max"] <= 600.0 and speed["out_of_rated"] == 0
    assert arm["rejected"] == 0
    assert max(arm["max_step_rad"]) <= max(limits.joints.velocity_max_rad_s) * PERIOD + 1e-12
    reasons = {(e["interface"], e["reason"]) for e in report.supervisor_events}
    assert ("actuator/force", "above maximum 65") in reasons
    assert ("spindle/speed", "above maximum 600") in reasons
    assert ("arm/joint_1/velocity", "joint speed limit") in reasons


def test_a_device_that_never_answers_fails_the_handshake_naming_it(tmp_path):
    limits = _limits()
    with EmulatorSet({"actuator": ("--drop-prob", "1")}) as emus:
        ep = Endpoints(*(("127.0.0.1", emus[d].port) for d in DEVICES))
        with network_backend(ep, PERIOD) as backend:
            hw = supervised(backend, limits, PERIOD)
            config = DryRunConfig(handshake_timeout_s=0.3)
            with pytest.raises(HardwareError, match=r"no readback from actuator within 0\.3 s of the start"):
                run_dry_run(hw, default_trajectory(1.0, PERIOD), limits, tmp_path / "log.h5", config)
        assert emus["arm"].stats()["q_ref_min"] is None  # the arm was never enabled
    log = read_log(tmp_path / "log.h5")  # the log of the failed start is still written
    assert set(log["cycles"]["phase"].tolist()) == {PHASES["handshake"]}
    assert '"status": "error"' in log["attrs"]["report"]


def _listening_addresses(pid: int) -> list[str]:
    """Local addresses of the TCP/UDP sockets process ``pid`` holds (from /proc)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        with contextlib.suppress(OSError):
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
            if link.startswith("socket:["):
                inodes.add(link[8:-1])
    addrs = []
    for table in ("tcp", "udp", "tcp6", "udp6"):
        with open(f"/proc/{pid}/net/{table}") as f:
            for row in f.readlines()[1:]:
                cols = row.split()
                if cols[9] in inodes:
                    addrs.append(cols[1].split(":")[0])
    return addrs


def test_emulators_listen_on_loopback_only_unless_a_flag_says_so(shared_emulators):
    loopback = "0100007F"  # 127.0.0.1 in /proc/net byte order
    for d in DEVICES:
        addrs = _listening_addresses(shared_emulators[d].pid)
        assert len(addrs) >= 2 and set(addrs) == {loopback}, (d, addrs)
    emu = spawn_emulator("spindle", "--host", "0.0.0.0")
    try:
        with pytest.raises(HardwareError, match=r"refusing to bind '0\.0\.0\.0'.*--allow-non-loopback"):
            wait_ready(emu)
    finally:
        emu.stop()


def test_dry_run_cli_writes_the_log_and_the_report(tmp_path, capsys):
    rc = cli_main(["dry-run", "--duration-s", "0.6", "--out", str(tmp_path), "--force-n", "30"])
    out = capsys.readouterr().out
    assert rc in (0, 3), out  # 3: a busy machine tripped the watchdog, still a clean stop
    assert (tmp_path / "dry_run.h5").is_file() and (tmp_path / "report.json").is_file()
    assert f"log: {tmp_path / 'dry_run.h5'}" in out and "cycle time [ms]: p50" in out
    assert "nan" not in out.split("tracking")[0].lower()
