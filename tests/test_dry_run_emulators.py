"""Each emulated device goes to its own safe state when its commands stop, within its communication timeout."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymodbus.client import ModbusTcpClient

from cell.dry_run.emulators.devices import ForceActuatorModel, SpindleModel
from cell.dry_run.emulators.faults import Faults
from cell.dry_run.emulators.launch import EmulatorSet
from cell.dry_run.kinematics import HOME_Q
from cell.hardware.arm_backend import JointStreamBackend
from cell.hardware.modbus_backend import ModbusDeviceBackend
from cell.hardware.registers import DEFAULT_REGISTERS, comm_timeouts_s, load_device_map
from models.errors import ConfigError


def test_the_spindle_model_starts_ramping_down_at_the_timeout_instant():
    spindle = SpindleModel(accel_rpm_s=1500.0, decel_rpm_s=1500.0, comm_timeout_s=0.2, now_s=0.0)
    for k in range(60):  # commands every 10 ms up to 0.59 s: at 400 rpm from 0.27 s on
        spindle.command(True, 400.0, 0.01 * k)
    spindle.advance(0.59 + 0.199)  # just before the timeout: still at speed
    assert spindle.speed == pytest.approx(400.0) and not spindle.timed_out()
    spindle.advance(0.59 + 0.2 + 0.1)  # 0.1 s past it, in one step: ramped down from the instant
    assert spindle.speed == pytest.approx(400.0 - 1500.0 * 0.1) and spindle.target() == 0.0


def test_the_actuator_model_lets_the_force_go_from_the_timeout_instant():
    act = ForceActuatorModel(tau_s=0.03, stroke_m=0.025, speed_m_s=0.15, comm_timeout_s=0.2, now_s=0.0)
    for k in range(50):
        act.command(True, 40.0, 0.01 * k)
    act.advance(0.49 + 0.199)
    f0 = act.force
    assert f0 == pytest.approx(40.0, abs=1e-3)
    act.advance(0.49 + 0.2 + 0.06)  # the timeout fell inside this step: the force decays from it
    assert act.force == pytest.approx(f0 * math.exp(-0.06 / 0.03), rel=1e-6) and act.target() == 0.0


@pytest.mark.parametrize(
    ("device", "interface", "setpoint", "actual"),
    [("spindle", "spindle/speed", 400.0, "speed_actual"), ("actuator", "actuator/force", 40.0, "force_actual")],
)
def test_a_modbus_emulator_whose_commands_stop_goes_to_its_safe_state_within_its_timeout(
    device, interface, setpoint, actual
):
    m = load_device_map(device)
    timeout = comm_timeouts_s()[device]
    bit = m.bit("comm_timeout")
    with EmulatorSet() as emus:
        backend = ModbusDeviceBackend(device, "127.0.0.1", emus[device].port, m, 0.05)
        client = ModbusTcpClient("127.0.0.1", port=emus[device].port)
        with backend:
            assert client.connect()
            state: dict[str, float] = {}
            t_end = time.monotonic() + 0.6
            while time.monotonic() < t_end:  # 0.6 s of commands: up to speed (or force)
                now = time.monotonic()
                backend.read(state, now)
                backend.write({f"{device}/enable": 1.0, interface: setpoint}, now)
                time.sleep(0.002)
            backend.read(state, time.monotonic())
            t_last = state[f"{device}/answered_at"]  # the last command block the device answered

            def read():  # a plain register read (FC3) is no command: it does not feed the timeout
                rr = client.read_holding_registers(m.read_address, count=len(m.state), device_id=m.device_id)
                return time.monotonic(), m.decode_state(list(rr.registers))

            rows = []
            while time.monotonic() < t_last + timeout + 0.15:
                rows.append(read())
                time.sleep(0.005)
            client.close()
    before = [(t, s) for t, s in rows if t < t_last + timeout - 0.01]
    after = [(t, s) for t, s in rows if int(s["status_word"]) & bit]
    assert before and all(not int(s["status_word"]) & bit for _, s in before)
    assert all(s[actual] == pytest.approx(setpoint, rel=0.02) for _, s in before)  # held while commands were live
    assert after and after[0][0] - t_last <= timeout + 0.03  # the timeout bit came within its timeout (+ a poll)
    assert after[0][0] - t_last >= timeout - 0.005
    assert after[-1][1][actual] < 0.9 * setpoint  # and it went towards its safe state (zero)


def test_the_arm_emulator_whose_commands_stop_holds_its_position_after_its_timeout(tmp_path):
    registers = tmp_path / "registers.toml"  # a 200 ms arm timeout: observable on a busy machine
    registers.write_text(DEFAULT_REGISTERS.read_text().replace("comm_timeout_s = 0.02", "comm_timeout_s = 0.2", 1))
    q0 = np.array(HOME_Q)
    with EmulatorSet({"arm": ("--registers", str(registers), "--q0", ",".join(map(str, q0)))}) as emus:
        arm = JointStreamBackend("127.0.0.1", emus["arm"].port, period_s=0.002)
        with arm:
            state: dict[str, float] = {}
            t0 = time.monotonic()
            while time.monotonic() - t0 < 0.3:  # joint 1 moving at 0.5 rad/s
                now = time.monotonic()
                q = q0 + np.array([0.5 * (now - t0), 0, 0, 0, 0, 0])
                cmd = {f"arm/joint_{k + 1}/position": q[k] for k in range(6)}
                cmd |= {f"arm/joint_{k + 1}/velocity": (0.5 if k == 0 else 0.0) for k in range(6)}
                arm.read(state, now)
                arm.write(cmd | {"arm/enable": 1.0}, now)
                time.sleep(0.002)
            t_last = time.monotonic()
            early = emus["arm"].stats()
            time.sleep(0.35)
            late = emus["arm"].stats()
            time.sleep(0.2)
            later = emus["arm"].stats()
    assert early["comm_timeout_s"] == pytest.approx(0.2)
    assert not early["holding"] and late["holding"] and later["holding"]
    assert late["q"] == later["q"]  # it holds: no motion after the timeout
    assert late["q"][0] - q0[0] == pytest.approx(0.5 * (t_last - t0), abs=0.02)  # it held near the last reference


@pytest.mark.parametrize(
    ("request_", "message"),
    [
        ({"fault": "false"}, "faults request: faults.fault = 'false' is not true or false; allowed: true or false"),
        ({"drop_prob": 2}, "faults.drop_prob = 2 is out of range; allowed: a finite number in [0, 1]"),
        ({"delay_s": "x"}, "faults.delay_s = 'x' is not a number; allowed: a finite number in [0, 10] s"),
        ({"dorp_prob": 1.0}, "faults.dorp_prob: unknown key; did you mean 'drop_prob'?"),
    ],
)
def test_a_fault_request_is_checked_like_a_config_table(request_, message):
    faults = Faults()
    with pytest.raises(ConfigError) as err:
        faults.update({"op": "faults", **request_})
    assert message in str(err.value), str(err.value)
    assert faults.as_dict() == {"delay_s": 0.0, "drop_prob": 0.0, "fault": False, "stall": False}  # nothing applied
    faults.update({"op": "faults", "drop_prob": 1, "stall": True})
    assert (faults.drop_prob, faults.stall, faults.fault) == (1.0, True, False)
