"""Modbus TCP emulator of the spindle drive or the force actuator (a pymodbus server process)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time

from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from cell.dry_run.emulators.devices import (
    FAULT_INJECTED,
    FAULT_REQUEST,
    ForceActuatorModel,
    SpindleModel,
)
from cell.dry_run.emulators.faults import (
    Faults,
    WireStats,
    announce_ready,
    check_bind_host,
    emulator_parser,
    run_emulator,
    start_control_port,
)
from cell.hardware.registers import DeviceMap, load_device_map

_SETPOINT = {"spindle": "speed_setpoint", "actuator": "force_setpoint"}
_ACTUAL = {"spindle": "speed_actual", "actuator": "force_actual"}


class ModbusDeviceEmulator:
    """Device model + register map + faults behind one pymodbus ``SimDevice``.

    Run ``python -m cell.dry_run.emulators.modbus_device --device spindle --port 0``; it
    prints one line ``READY {"device": ..., "port": ..., "control_port": ...}`` on stdout once
    it listens. It serves the register map of ``assets/hil/registers.toml``, applies every
    command block to the device model, and rejects (does not apply, sets status bit
    ``command_rejected``) a set-point outside the device's rated range. Faults are injected at
    start-up (flags) or at run time over the control port (see ``faults``).
    """

    def __init__(self, device: str, device_map: DeviceMap, faults: Faults):
        """Build the emulator.

        Args:
            device: ``spindle`` or ``actuator``.
            device_map: Its register map.
            faults: The injected faults (shared with the control port).
        """
        self.device, self.map, self.faults = device, device_map, faults
        p, now = device_map.model, time.monotonic()
        if device == "spindle":
            self.model: SpindleModel | ForceActuatorModel = SpindleModel(
                p["accel_rpm_s"], p["decel_rpm_s"], p["comm_timeout_s"], now
            )
        else:
            self.model = ForceActuatorModel(p["tau_s"], p["stroke_m"], p["speed_m_s"], p["comm_timeout_s"], now)
        self.wire = WireStats(device_map.rated)
        self.sequence_echo = 0
        self.rejected = False
        self.commands = 0
        size = max(r.address for r in device_map.state) + 1
        self.block = SimData(address=0, count=size, values=0, datatype=DataType.REGISTERS)

    def sim_device(self) -> SimDevice:
        """Return the pymodbus device whose action hook runs this emulator."""
        return SimDevice(id=self.map.device_id, simdata=[self.block], action=self.action)

    def stats(self) -> dict:
        """Return the wire statistics for the control port."""
        return {"commands": self.commands, "setpoints": self.wire.data}

    async def action(self, function_code, start_address, address, count, registers, set_values):
        """pymodbus access hook: apply written command blocks, refresh the state on reads."""
        now = time.monotonic()
        m = self.map
        if set_values is not None:
            if address != m.write_address or len(set_values) != len(m.command):
                return None  # plain register write outside the command block: stored as is
            if self.faults.stall:
                return None
            cmd = m.decode_command(list(set_values))
            name = _SETPOINT[self.device]
            self.commands += 1
            ok = self.wire.record(name, cmd[name])
            self.rejected = not ok
            enable = bool(int(cmd["control_word"]) & 1)
            if int(cmd["control_word"]) & 2 and not self.faults.fault:
                self.model.fault_code = 0
            setpoint = cmd[name] if ok else self.model.setpoint
            if not ok and self.model.fault_code == 0:
                self.model.fault_code = FAULT_REQUEST
            self.model.command(enable, setpoint, now)
            self.sequence_echo = int(cmd["sequence"])
            return None
        if self.faults.delay_s > 0.0:
            await asyncio.sleep(self.faults.delay_s)
        if not self.faults.stall:
            self._refresh(registers, start_address, time.monotonic())
        return None

    def _refresh(self, registers, start_address: int, now: float) -> None:
        model, m = self.model, self.map
        model.advance(now)
        if self.faults.fault:
            model.fault_code = FAULT_INJECTED
        status = m.bit("ready")
        if model.enabled:
            status |= m.bit("enabled")
        if model.at_setpoint():
            status |= m.bit("at_setpoint")
        if model.fault_code:
            status |= m.bit("fault")
        if self.rejected:
            status |= m.bit("command_rejected")
        if now - model.last_cmd_t > model.comm_timeout:
            status |= m.bit("comm_timeout")
        values = {
            "status_word": float(status),
            _ACTUAL[self.device]: model.speed if self.device == "spindle" else model.force,
            "sequence_echo": float(self.sequence_echo),
            "fault_code": float(model.fault_code),
        }
        if isinstance(model, ForceActuatorModel):
            if model.end_of_stroke():
                values["status_word"] = float(status | m.bit("end_of_stroke"))
            values["position_actual"] = model.position
        words = m.encode_state(values)
        i0 = m.read_address - start_address
        registers[i0 : i0 + len(words)] = words

    def trace_packet(self, sending: bool, data: bytes) -> bytes:
        """pymodbus packet hook: an empty reply is never sent (the drop fault)."""
        if sending and self.faults.drop():
            return b""
        return data


async def serve(args: argparse.Namespace) -> None:
    """Start the Modbus server and the control port, print READY, serve until killed."""
    host = check_bind_host(args.host, args.allow_non_loopback)
    faults = Faults()
    faults.update({"delay_s": args.delay_s, "drop_prob": args.drop_prob})  # validated
    emu = ModbusDeviceEmulator(args.device, load_device_map(args.device, args.registers), faults)
    server = ModbusTcpServer(emu.sim_device(), address=(host, args.port), trace_packet=emu.trace_packet)
    await server.serve_forever(background=True)
    port = server.transport.sockets[0].getsockname()[1]
    control = await start_control_port(faults, emu.stats, args.control_port)
    announce_ready({"device": args.device, "port": port, "control_port": control})
    await asyncio.Event().wait()


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point of the Modbus device emulator."""
    ap = emulator_parser(__doc__.splitlines()[0], "Modbus TCP port")
    ap.add_argument("--device", choices=sorted(_SETPOINT), required=True)
    args = ap.parse_args(argv)
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)
    return run_emulator(serve, args)


if __name__ == "__main__":
    sys.exit(main())
