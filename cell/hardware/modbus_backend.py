"""Modbus TCP backend of a fieldbus device (spindle drive, force actuator), via pymodbus."""

from __future__ import annotations

from collections.abc import Mapping

from cell.hardware.interface import HardwareBackend
from cell.hardware.modbus_link import InlineModbusLink, ThreadModbusLink
from cell.hardware.registers import DeviceMap
from cell.hardware.specs import InterfaceSpec, health_specs
from models.errors import HardwareError, unknown_name

_SETPOINTS = {"spindle": "speed_setpoint", "actuator": "force_setpoint"}
_LINKS = {"inline": InlineModbusLink, "thread": ThreadModbusLink}


class ModbusDeviceBackend(HardwareBackend):
    """One Modbus TCP device, exchanged once per control cycle with one FC23 request.

    ``write`` encodes the command block (``control_word``, the set-point, ``sequence``)
    and submits it when no request is in flight; ``read`` takes the reply, if any. A
    readback is *fresh* when it answers the latest submitted block: the device copies
    ``sequence`` into ``sequence_echo`` when it applies a block, so a reply that only
    repeats an older echo (a stalled device) is not fresh either. ``answered_at`` is the
    time the block a fresh reply answers was submitted.
    """

    def __init__(
        self,
        component: str,
        host: str,
        port: int,
        device_map: DeviceMap,
        timeout_s: float = 0.003,
        transport: str = "inline",
    ):
        """Describe the device link.

        Args:
            component: Component name, ``spindle`` or ``actuator``.
            host: Device address.
            port: Modbus TCP port.
            device_map: Its register map.
            timeout_s: Reply timeout of one request [s] (about 1.5 control periods: a single
                lost reply then costs two cycles, less than the watchdog's stall limit).
            transport: ``inline`` (non-blocking, in the control thread) or ``thread``.
        """
        if component not in _SETPOINTS:
            raise unknown_name("Modbus component", component, _SETPOINTS)
        if transport not in _LINKS:
            raise unknown_name("Modbus transport", transport, _LINKS)
        self.name = component
        self.map = device_map
        self.link = _LINKS[transport](host, port, device_map, timeout_s)
        self._setpoint = device_map.command_register(_SETPOINTS[component])
        self._fault_mask = device_map.bit("fault")
        self._state_regs = [r for r in device_map.state if r.interface]
        self._echo = device_map.state_register("sequence_echo")
        self._status = device_map.state_register("status_word")
        self._seq = 0
        self._sent_at = float("nan")  # when the block with sequence ``_seq`` was sent [s]
        self._answered_at = float("nan")
        # per-cycle decoding without building dicts: (interface, register, word index)
        at = {r.name: i for i, r in enumerate(device_map.state)}
        self._decoders = [(r.interface, r, at[r.name]) for r in self._state_regs]
        self._echo_at, self._status_at, self._n_state = at[self._echo.name], at[self._status.name], len(at)
        self._key_fault, self._key_fresh = f"{component}/fault", f"{component}/fresh"
        self._key_answered = f"{component}/answered_at"
        self._key_connected, self._key_enable = f"{component}/connected", f"{component}/enable"

    @property
    def stats(self) -> dict[str, int]:
        """Request, reply, error and abandoned-request counts of the link."""
        return self.link.stats

    def state_interfaces(self) -> tuple[InterfaceSpec, ...]:
        own = f"{self.name}/status"
        specs = [InterfaceSpec(r.interface, r.unit, r.name) for r in self._state_regs if r.interface != own]
        return (*specs, *health_specs(self.name))

    def command_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return (
            InterfaceSpec(f"{self.name}/enable", "1", "1 enables the device"),
            InterfaceSpec(self._setpoint.interface, self._setpoint.unit, self._setpoint.name),
        )

    def connect(self) -> None:
        """Connect to the device; raises HardwareError naming it when it is absent."""
        try:
            self.link.connect()
        except HardwareError as exc:
            raise HardwareError(f"{self.name} drive: {exc}") from exc

    def close(self) -> None:
        self.link.close()

    def read(self, state: dict[str, float], now_s: float) -> None:
        words = self.link.poll()
        fresh = False
        if words is not None:
            if len(words) != self._n_state:
                self.map.decode_state(words)  # raises, naming the sizes
            fresh = int(self._echo.decode(words[self._echo_at])) == self._seq
            if fresh:
                self._answered_at = self._sent_at
            for name, reg, at in self._decoders:
                state[name] = reg.decode(words[at])
            status = int(self._status.decode(words[self._status_at]))
            state[self._key_fault] = 1.0 if status & self._fault_mask else 0.0
        state[self._key_fresh] = 1.0 if fresh else 0.0
        state[self._key_answered] = self._answered_at
        state[self._key_connected] = 1.0 if self.link.connected else 0.0

    def write(self, command: Mapping[str, float], now_s: float) -> None:
        seq = (self._seq + 1) & 0xFFFF
        values = {
            "control_word": 1.0 if command[self._key_enable] >= 0.5 else 0.0,
            self._setpoint.name: command[self._setpoint.interface],
            "sequence": float(seq),
        }
        words = self.map.encode_command(values)  # SafetyLimitError if a value does not fit
        if self.link.submit(words, now_s):
            self._seq, self._sent_at = seq, now_s
