"""The hardware boundary without processes: register maps, GJS1, supervisor, watchdog, limits, backends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cell.dry_run.emulators.twin import make_twin
from cell.dry_run.kinematics import HOME_Q, DHArm, jacobian, pose_error, retract_target
from cell.dry_run.log import HilLog, read_log
from cell.dry_run.runner import DryRunConfig, run_dry_run
from cell.dry_run.stack import default_trajectory, supervised
from cell.dry_run.trajectory import raster_trajectory
from cell.dry_run.twin_backend import TwinBackend
from cell.hardware import joint_stream as gjs
from cell.hardware.interface import CompositeBackend, HardwareBackend
from cell.hardware.limits import HardwareLimits, load_limits
from cell.hardware.registers import load_device_map
from cell.hardware.specs import InterfaceSpec
from cell.hardware.supervisor import SafetySupervisor
from cell.hardware.watchdog import SafeStop, Watchdog
from controllers.safety import SetpointLimits
from models.errors import ConfigError, HardwareError, SafetyLimitError

ARM = DHArm()
Q_NAMES = [f"arm/joint_{k}/position" for k in range(1, 7)]


def _command(q=HOME_Q, force=40.0, rpm=400.0, enable=1.0) -> dict[str, float]:
    cmd = {"arm/enable": 1.0, "spindle/enable": enable, "spindle/speed": rpm}
    cmd |= {"actuator/enable": enable, "actuator/force": force}
    for i, name in enumerate(Q_NAMES):
        cmd[name] = float(q[i])
        cmd[name.replace("position", "velocity")] = 0.0
    return cmd


def _state(q=HOME_Q) -> dict[str, float]:
    return {name: float(q[i]) for i, name in enumerate(Q_NAMES)}


def _supervisor() -> SafetySupervisor:
    sup = SafetySupervisor(load_limits(), ARM.tool_position, 0.002)
    sup.check(_command(), _state(), 0, 0.0)  # first cycle sets the previous reference
    return sup


def test_register_map_round_trips_and_refuses_values_that_do_not_fit():
    m = load_device_map("spindle")
    words = m.encode_command({"control_word": 1, "speed_setpoint": 412.3, "sequence": 7})
    assert m.decode_command(words) == pytest.approx({"control_word": 1, "speed_setpoint": 412.3, "sequence": 7})
    state = m.decode_state(m.encode_state({"speed_actual": -12.5, "status_word": 9}))
    assert state["speed_actual"] == pytest.approx(-12.5)
    with pytest.raises(SafetyLimitError, match=r"register speed_setpoint = 7000\.0 rpm does not fit u16"):
        m.command_register("speed_setpoint").encode(7000.0)


def test_register_map_with_a_gap_is_refused_naming_the_register(tmp_path):
    text = load_device_map.__globals__["DEFAULT_REGISTERS"].read_text()
    bad = tmp_path / "registers.toml"
    bad.write_text(text.replace('name = "speed_setpoint"\naddress = 1', 'name = "speed_setpoint"\naddress = 5'))
    where = rf"^register file '{bad}': spindle.command\[1\] \(speed_setpoint\).address = 5: "
    with pytest.raises(
        ConfigError, match=where + r"the command block must be contiguous from write_address = 0; allowed: 1$"
    ):
        load_device_map("spindle", bad)
    with pytest.raises(ConfigError, match="unknown Modbus device 'chiller'; known: actuator, spindle"):
        load_device_map("chiller")
    bad.write_text(text.replace("comm_timeout_s = 0.2", "comm_timout_s = 0.2", 1))
    with pytest.raises(ConfigError, match=r"spindle.model.comm_timout_s: unknown key; did you mean 'comm_timeout_s'\?"):
        load_device_map("actuator", bad)  # the whole file is checked, whichever device is asked for


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            'name = "fault_code"',
            'name = "fault_codes"',
            "spindle.state = ['status_word', 'speed_actual', 'sequence_echo', ",
        ),
        (
            'name = "sequence"\naddress = 2',
            'name = "seq"\naddress = 2',
            "spindle.command[2] (seq).name = 'seq': the backend",
        ),
        ('interface = "spindle/speed"', 'interface = "spindle/sped"', "(speed_setpoint).interface = 'spindle/sped': "),
        (
            "speed_setpoint = [0.0, 600.0]",
            "speed_setpoint = [0.0, 7000.0]",
            "spindle.rated.speed_setpoint[1] = 7000.0: ",
        ),
        ("ready = 0", "ready = 3", "spindle.status_bits.fault = 3: ready has this bit too; allowed: a bit of its own"),
        ('type = "u16"', 'type = "u32"', "spindle.command[0] (control_word).type = 'u32' is not one of the choices"),
    ],
)
def test_register_file_holds_the_registers_the_backend_and_emulators_use(tmp_path, old, new, message):
    bad = tmp_path / "registers.toml"
    bad.write_text(load_device_map.__globals__["DEFAULT_REGISTERS"].read_text().replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_device_map("spindle", bad)
    assert str(err.value).startswith(f"register file '{bad}': ") and message in str(err.value), str(err.value)


def test_gjs1_datagrams_round_trip_and_malformed_ones_are_refused():
    q = np.linspace(-1, 1, 6)
    data = gjs.pack_command(gjs.FLAG_ENABLE, 41, 123456789, 2000, q, -q)
    assert len(data) == gjs.COMMAND.size == 120 and gjs.STATE.size == 128
    cmd = gjs.unpack_command(data)
    assert (cmd.flags, cmd.seq, cmd.t_send_ns, cmd.period_us) == (1, 41, 123456789, 2000)
    assert np.allclose(cmd.q_ref, q) and np.allclose(cmd.qd_ff, -q)
    state = gjs.unpack_state(gjs.pack_state(gjs.STATUS_FAULT, 9, 41, 5, 6, q, q))
    assert (state.status, state.seq, state.echo_seq) == (gjs.STATUS_FAULT, 9, 41)
    with pytest.raises(HardwareError, match="GJS1 command is 120 bytes; got 119"):
        gjs.unpack_command(data[:-1])
    assert gjs.seq_newer(0, 0xFFFFFFFF) and not gjs.seq_newer(5, 5) and not gjs.seq_newer(4, 5)


def test_supervisor_clamps_force_and_spindle_and_records_each_event():
    sup = _supervisor()
    sent = sup.check(_command(force=100.0, rpm=900.0), _state(), 1, 0.002)
    assert sent["actuator/force"] == 65.0 and sent["spindle/speed"] == 600.0
    assert [(e.interface, e.action, e.reason) for e in sup.events] == [
        ("actuator/force", "clamp", "above maximum 65"),
        ("spindle/speed", "clamp", "above maximum 600"),
    ]
    sent = sup.check(_command(force=5.0, rpm=math.nan), _state(), 2, 0.004)
    assert sent["actuator/force"] == 0.0 and sent["spindle/speed"] == 0.0
    assert [e.reason for e in sup.events[2:]] == ["below minimum 15", "not a finite non-negative value"]


def test_supervisor_sends_zero_force_while_the_actuator_is_disabled():
    sup = _supervisor()
    sent = sup.check(_command(force=40.0, rpm=300.0, enable=0.0), _state(), 1, 0.002)
    assert sent["actuator/force"] == 0.0 and sent["spindle/speed"] == 0.0
    assert {e.reason for e in sup.events} == {"must be 0 while disabled"}


def test_supervisor_limits_joint_speed_and_holds_a_reference_outside_the_workspace():
    sup = _supervisor()
    q = np.array(HOME_Q)
    sent = sup.check(_command(q + np.array([0.5, 0, 0, 0, 0, 0])), _state(), 1, 0.002)
    assert sent[Q_NAMES[0]] == pytest.approx(q[0] + 1.0 * 0.002)  # 1 rad/s limit on joint 1
    assert sup.events[-1].reason == "joint speed limit" and sup.events[-1].sent == pytest.approx(1.0)
    low = load_limits().with_values("workspace", min_m=(-0.9, -0.9, 0.4))
    sup = SafetySupervisor(low, ARM.tool_position, 0.002)
    sent = sup.check(_command(), _state(), 0, 0.0)  # home tool height is 0.315 m < 0.4 m
    assert sup.events[-1].reason == "tool leaves the workspace box on axis z"
    assert [sent[n] for n in Q_NAMES] == pytest.approx(list(HOME_Q))  # measured pose held


def test_composite_backend_refuses_two_backends_claiming_one_interface():
    class Dummy(HardwareBackend):
        def __init__(self, name):
            self.name = name

        def state_interfaces(self):
            return (InterfaceSpec("spindle/speed", "rpm"),)

        def command_interfaces(self):
            return ()

    with pytest.raises(ConfigError, match="state interface 'spindle/speed' is claimed by both 'a' and 'b'"):
        CompositeBackend([Dummy("a"), Dummy("b")])


def _readback(t_sent: float, fresh: bool = True, device: str = "spindle") -> dict[str, float]:
    return {f"{device}/fresh": float(fresh), f"{device}/answered_at": t_sent, f"{device}/connected": 1.0}


def test_watchdog_trips_when_the_readback_gets_older_than_the_limit_and_names_a_device_stall():
    period = 0.002
    wd = Watchdog(("spindle",), {"spindle": 0.010}, period)
    assert wd.update(_readback(0.0), 1, period) is None  # answers the command sent at t = 0
    assert wd.update(_readback(period, fresh=False), 2, 2 * period) is None  # 4 ms old: late
    assert wd.update(_readback(2 * period), 3, 3 * period) is None
    assert [(e.kind, e.cause, e.age_s) for e in wd.events] == [
        ("late", "device", pytest.approx(0.004)),
        ("recovered", "device", pytest.approx(0.004)),
    ]
    trips = [wd.update(_readback(0.0, fresh=False), k, k * period) for k in range(4, 12)]
    # the last fresh readback answers the command of t = 4 ms: over 10 ms from t = 16 ms on (cycle 8)
    assert [t is not None for t in trips] == [False, False, False, False, True, False, False, False]
    assert trips[4].kind == "stall" and trips[4].cause == "device" and trips[4].age_s == pytest.approx(0.012)
    assert wd.trip is trips[4]
    wd2 = Watchdog(("arm",), {"arm": 0.1}, 0.002)
    fault = _readback(0.0, device="arm") | {"arm/fault": 1.0}
    assert wd2.update(fault, 0, 0.002).kind == "fault"


def test_a_late_loop_is_a_host_stall_even_when_the_readback_it_then_finds_is_fresh():
    period = 0.002
    wd = Watchdog(("arm", "spindle"), {"arm": 0.010, "spindle": 0.010}, period)
    for k in range(1, 5):
        assert wd.update(_readback((k - 1) * period) | _readback((k - 1) * period, device="arm"), k, k * period) is None
    # the loop is stopped for 20 ms after cycle 4; cycle 5 finds the answers to cycle 4's commands
    t5 = 4 * period + 0.020
    trip = wd.update(_readback(4 * period) | _readback(4 * period, device="arm"), 5, t5)
    assert trip is not None and (trip.kind, trip.cause, trip.device) == ("stall", "host", "arm")
    assert [e.cause for e in wd.events if e.kind == "stall"] == ["host", "host"]
    assert "the loop itself 18.0 ms late, the device 0.0 ms behind" in trip.detail


def test_a_host_stall_stays_a_host_stall_while_the_device_catches_up_after_it():
    period = 0.002
    wd = Watchdog(("arm",), {"arm": 0.050}, period)
    for k in range(1, 5):
        wd.update(_readback((k - 1) * period, device="arm"), k, k * period)
    t = 4 * period + 0.020  # the loop was stopped for 20 ms (18 ms late) after cycle 4
    wd.update(_readback(3 * period, fresh=False, device="arm"), 5, t)
    for k in range(6, 10):  # on time again; the arm, timed out during the stop, answers 8 ms later
        t += period
        wd.update(_readback(3 * period, fresh=False, device="arm"), k, t)
    wd.update(_readback(t, device="arm"), 10, t + period)
    late = [(e.kind, e.cause) for e in wd.events]
    assert late == [("late", "host"), ("recovered", "host")], late  # 18 of its 30 ms were the host's
    assert wd.events[-1].age_s == pytest.approx(0.030)


def test_a_device_that_stops_answering_on_a_busy_host_is_still_a_device_stall():
    period = 0.002
    wd = Watchdog(("arm",), {"arm": 0.020}, period)
    wd.update(_readback(0.0, device="arm"), 0, period)
    t, trips = period, []
    for k in range(1, 12):  # the loop runs every 3 ms (1 ms late each time); the arm no longer answers
        t += 0.003
        trips.append(wd.update(_readback(0.0, fresh=False, device="arm"), k, t))
    trip = next(e for e in trips if e is not None)
    assert (trip.kind, trip.cause) == ("stall", "device")


def test_safe_stop_zeroes_force_ramps_the_spindle_down_and_retracts_along_the_normal():
    limits = load_limits()
    stop = SafeStop(limits, lambda q, n, d: retract_target(ARM, q, n, d), 0.002)
    q = np.array(HOME_Q)
    normal = np.array([0.0, 0.0, 1.0])
    stop.start(q, q, normal, 0.0)
    state = {"spindle/connected": 1.0, "spindle/speed": 300.0}
    cmd = stop.command(state, 0.002)
    assert (cmd["actuator/force"], cmd["actuator/enable"], cmd["spindle/speed"]) == (0.0, 0.0, 0.0)
    assert cmd["spindle/enable"] == 1.0 and not stop.done  # the drive ramps down while enabled
    for k in range(2, 1000):
        cmd = stop.command(state | {"spindle/speed": 0.0}, 0.002 * k)
    assert stop.done
    moved = ARM.tool_position([cmd[n] for n in Q_NAMES]) - ARM.tool_position(q)
    assert moved == pytest.approx(normal * limits.safe_stop.retract_m, abs=1e-6)


def test_jacobian_maps_a_small_joint_step_to_the_pose_change():
    q = np.array(HOME_Q)
    dq = 1e-5 * np.array([1, -2, 1.5, 0.5, -1, 2])
    p0, r0 = ARM.tool_pose(q)
    p1, r1 = ARM.tool_pose(q + dq)
    assert jacobian(ARM, q) @ dq == pytest.approx(pose_error(p0, r0, p1, r1), abs=1e-9)  # O(dq^2)


def test_raster_keeps_the_tool_height_and_joint_speeds_below_the_limits():
    traj = raster_trajectory(HOME_Q, duration_s=2.0, spin_up_s=0.2)
    z = [ARM.tool_position(q)[2] for q in traj.q[::50]]
    assert np.ptp(z) < 1e-5  # 2 mm IK knots, linear in joint space between them
    speed = np.abs(np.diff(traj.q, axis=0)).max(axis=0) / traj.dt_s
    assert np.all(speed < np.asarray(HardwareLimits().joints.velocity_max_rad_s))
    assert traj.force_n[0] == 0.0 and traj.force_n[-1] == 40.0


def test_limits_out_of_range_are_refused_naming_the_file_the_field_and_the_range(tmp_path):
    bad = tmp_path / "limits.toml"
    where = f"^limits file '{bad}': "
    bad.write_text("format_version = 1\n[force]\nmin_n = 15.0\nmax_n = 5.0\n")
    with pytest.raises(
        ConfigError, match=where + r"force.max_n = 5.0 N is out of range; allowed: a finite number in \[15, 65\] N$"
    ):
        load_limits(bad)
    bad.write_text("format_version = 1\n[force]\nmin_n = 40.0\nmax_n = 30.0\n")
    below = r"force.max_n = 30.0 N: below force.min_n = 40 N; allowed: a finite number in \[40, 65\] N$"
    with pytest.raises(ConfigError, match=where + below):
        load_limits(bad)
    bad.write_text('format_version = 1\n[watchdog]\nstall_limit_ms = { arm = "fast" }\n')
    fast = r"watchdog.stall_limit_ms.arm = 'fast' is not a number; allowed: a finite number in \[1, 10000\] ms$"
    with pytest.raises(ConfigError, match=where + fast):
        load_limits(bad)
    bad.write_text("format_version = 1\n[watchdog]\nstall_limit_ms = { arm = 0.5 }\n")
    with pytest.raises(
        ConfigError, match=r"stall_limit_ms.arm = 0.5 ms is out of range; allowed: a finite number in \[1, "
    ):
        load_limits(bad)
    bad.write_text("format_version = 1\n[joints]\nposition_min_rad = [0.0, 0, 0, 0, 0, 1.0]\n")
    bad.write_text(bad.read_text() + "position_max_rad = [1.0, 1.0, 1.0, 1.0, 1.0, -6.2832]\n")
    with pytest.raises(
        ConfigError, match=r"joints.position_max_rad\[5\] = -6.2832 rad: not above position_min_rad\[5\]"
    ):
        load_limits(bad)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[force]\nmax_force = 50.0\n", "force.max_force: unknown key; did you mean 'max_n'? known: min_n, max_n"),
        ("[watchdg]\n", "watchdg: unknown table; did you mean 'watchdog'? known: "),
        ("[safe_stop]\nstall_cycles = 3\n", "safe_stop.stall_cycles: unknown key; did you mean "),
        (
            "[spindle]\nmax_rpm = true\n",
            "spindle.max_rpm = True is not a number; allowed: a finite number in [100, 600] rpm",
        ),
        (
            "[joints]\nvelocity_max_rad_s = [1.0, 1.0]\n",
            "joints.velocity_max_rad_s = [1.0, 1.0] has too few items; allowed: a list of 6, each a finite number",
        ),
        ("[workspace]\nmin_m = [0.0, 0.0, nan]\n", "workspace.min_m[2] = nan m is not a finite number"),
        ("[workspace]\nmin_m = [0.0, 0.0, -0.5]\n", "allowed: a finite number in [-0.2, 0.9] m"),
        ("force = 5\n", "force = 5 is not a table; allowed: a table with keys min_n, max_n"),
    ],
)
def test_limits_file_is_strict_about_tables_keys_types_and_shapes(tmp_path, text, message):
    bad = tmp_path / "limits.toml"
    bad.write_text("format_version = 1\n" + text)
    with pytest.raises(ConfigError) as err:
        load_limits(bad)
    assert str(err.value).startswith(f"limits file '{bad}': ") and message in str(err.value), str(err.value)


def test_unreadable_hardware_files_name_the_file_and_what_is_wrong(tmp_path):
    with pytest.raises(ConfigError, match=rf"^limits file '{tmp_path}' is a folder; give a .toml file$"):
        load_limits(tmp_path)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match=rf"^limits file '{binary}' is not UTF-8 text \(byte 0\)"):
        load_limits(binary)
    binary.write_text("format_version = 2\n")
    with pytest.raises(ConfigError, match=rf"^limits file '{binary}': format_version = 2 is out of range; allowed: "):
        load_limits(binary)
    binary.write_text("[force]\n")
    with pytest.raises(ConfigError, match=rf"^limits file '{binary}': format_version: missing; allowed: 1$"):
        load_limits(binary)


def test_hardware_limits_derive_from_the_cells_and_may_only_narrow_them(tmp_path):
    cell, hw = SetpointLimits(), load_limits()
    assert (hw.force.min_n, hw.force.max_n) == cell.force_n and hw.spindle.max_rpm == cell.spindle_rpm[1]
    assert hw.workspace.reach_m == cell.reach_m and hw.workspace.shoulder_m == cell.shoulder_m
    box_min = (cell.workspace_x_m[0], cell.workspace_y_m[0], cell.workspace_z_m[0])
    assert HardwareLimits().workspace.min_m == box_min
    wide = tmp_path / "wide.toml"
    wide.write_text("format_version = 1\n[spindle]\nmax_rpm = 900.0\n")
    with pytest.raises(
        ConfigError, match=r"spindle.max_rpm = 900.0 rpm is out of range; allowed: a finite number in \[100, 600\]"
    ):
        load_limits(wide)


def test_supervisor_holds_a_reference_whose_tool_leaves_the_reach_shell():
    sup = SafetySupervisor(load_limits(), lambda q: np.array([0.05, 0.0, 0.2]), 0.002)  # 0.06 m from the shoulder
    sent = sup.check(_command(), _state(), 0, 0.0)
    assert [(e.action, e.reason) for e in sup.events] == [("reject", "tool outside the reach 0.2-1.05 m")]
    assert [sent[n] for n in Q_NAMES] == pytest.approx(list(HOME_Q))


def test_hil_log_is_written_atomically_and_reads_back(tmp_path):
    specs = (InterfaceSpec("spindle/speed", "rpm"),)
    log = HilLog(specs, specs, capacity=2)
    for k in range(5):
        log.append(0.002 * k, 10 + 0.002 * k, 1e-4, 2, {"spindle/speed": k}, {"spindle/speed": k}, {"spindle/speed": k})
    path = log.save(tmp_path / "run" / "log.h5", {"watchdog": [{"kind": "late"}]}, {"rate_hz": 500.0})
    assert sorted(p.name for p in path.parent.iterdir()) == ["log.h5"]
    back = read_log(path)
    assert back["cycles"]["index"].tolist() == [0, 1, 2, 3, 4] and back["cycles"]["wake_s"].tolist() == [1e-4] * 5
    assert back["state"][:, 0].tolist() == [0, 1, 2, 3, 4]
    assert back["events"]["watchdog"] == [{"kind": "late"}]


def test_dry_run_against_the_in_process_twin_completes_and_logs_every_cycle(tmp_path):
    limits = load_limits()
    traj = default_trajectory(0.6, 0.002)
    hw = supervised(TwinBackend(), limits, 0.002)
    report = run_dry_run(hw, traj, limits, tmp_path / "twin.h5", DryRunConfig(finish_timeout_s=1.0))
    assert report.status == "completed", report.summary()
    assert report.tracking["tool_position_m"]["rms"] < 1e-3
    assert report.tracking["spindle/speed_rpm"]["samples"] > 0
    assert report.supervisor_events == [] and report.safe_stop is None
    # the twin always answers: a late readback can only be the loop's own (a busy machine)
    assert {e["cause"] for e in report.watchdog_events} <= {"host"}
    assert report.stalls["device_stalls"] == 0
    log = read_log(tmp_path / "twin.h5")
    assert log["cycles"]["index"].tolist() == list(range(report.cycles))
    assert log["attrs"]["format"] == "grindcell-hil-log"


def test_the_arm_twin_is_pluggable_by_module_and_factory_name():
    twin = make_twin("cell.dry_run.emulators.twin:FirstOrderJointTwin", HOME_Q)
    twin.step(np.array(HOME_Q) + 0.01, np.zeros(6), 0.1)
    assert twin.q == pytest.approx(np.array(HOME_Q) + 0.01, abs=1e-5)
    with pytest.raises(ConfigError, match=r"twin 'plant' must be 'first-order', 'mujoco' or 'package\.module:factory'"):
        make_twin("plant", HOME_Q)


def test_a_dict_backend_serves_the_slot_interface_through_a_buffer_of_its_own():
    twin = TwinBackend()
    state, command = twin.slot_tables()
    q = state.view(*Q_NAMES)  # every other slot: positions and velocities alternate
    twin.read_slots()
    assert q.tolist() == pytest.approx(list(HOME_Q))
    command.set("spindle/enable", 1.0)
    command.view("spindle/speed")[0] = 250.0
    twin.write_slots()
    assert (twin.spindle.enabled, twin.spindle.setpoint) == (True, 250.0)
    assert twin.slot_tables() is twin.slot_tables()  # built once
