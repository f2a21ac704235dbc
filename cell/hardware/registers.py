"""Modbus register maps of the fieldbus devices: 16-bit registers, encoded and decoded, built from the register file."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from cell.hardware.register_file import DEFAULT_REGISTERS, comm_timeouts_s, load_registers
from models.errors import ConfigError, SafetyLimitError, unknown_name

_TYPES = {"u16": (0, 0xFFFF), "i16": (-0x8000, 0x7FFF)}
_MODBUS_DEVICES = ("spindle", "actuator")


@dataclass(frozen=True)
class Register:
    """One 16-bit register.

    Attributes:
        name: Register name, unique within its device.
        address: Modbus register address.
        type: ``u16`` or ``i16``.
        scale: Engineering units per LSB.
        unit: Engineering unit.
        interface: Boundary interface it carries, or ``""``.
    """

    name: str
    address: int
    type: str
    scale: float
    unit: str
    interface: str = ""

    def encode(self, value: float) -> int:
        """Return the raw 16-bit word for ``value`` [unit]; refuses values that do not fit."""
        raw = round(value / self.scale)
        low, high = _TYPES[self.type]
        if not (low <= raw <= high):
            raise SafetyLimitError(
                f"register {self.name} = {value!r} {self.unit} does not fit {self.type} "
                f"with scale {self.scale:g}; allowed [{low * self.scale:g}, {high * self.scale:g}]"
            )
        return raw & 0xFFFF

    def decode(self, word: int) -> float:
        """Return the engineering value [unit] of a raw 16-bit ``word``."""
        if self.type == "i16" and word >= 0x8000:
            word -= 0x10000
        return word * self.scale


@dataclass(frozen=True)
class DeviceMap:
    """Register map of one device: a contiguous command block and a contiguous state block."""

    name: str
    device_id: int
    write_address: int
    read_address: int
    command: tuple[Register, ...]
    state: tuple[Register, ...]
    status_bits: dict[str, int]
    rated: dict[str, tuple[float, float]]
    model: dict[str, float]

    def command_register(self, name: str) -> Register:
        """Return the command register called ``name``."""
        for r in self.command:
            if r.name == name:
                return r
        raise unknown_name(f"{self.name} command register", name, [r.name for r in self.command])

    def state_register(self, name: str) -> Register:
        """Return the state register called ``name``."""
        for r in self.state:
            if r.name == name:
                return r
        raise unknown_name(f"{self.name} state register", name, [r.name for r in self.state])

    def encode_command(self, values: dict[str, float]) -> list[int]:
        """Encode the command block; every command register must have a value."""
        missing = [r.name for r in self.command if r.name not in values]
        if missing:
            raise ConfigError(f"{self.name} command block misses {', '.join(missing)}")
        return [r.encode(values[r.name]) for r in self.command]

    def decode_command(self, words: list[int]) -> dict[str, float]:
        """Decode a command block (device side)."""
        return {r.name: r.decode(w) for r, w in zip(self.command, words)}

    def encode_state(self, values: dict[str, float]) -> list[int]:
        """Encode the state block (device side); missing values read as 0."""
        return [r.encode(values.get(r.name, 0.0)) for r in self.state]

    def decode_state(self, words: list[int]) -> dict[str, float]:
        """Decode a state block read from the device."""
        if len(words) != len(self.state):
            raise ConfigError(f"{self.name} state block has {len(self.state)} registers; got {len(words)}")
        return {r.name: r.decode(w) for r, w in zip(self.state, words)}

    def bit(self, name: str) -> int:
        """Return the status-word mask of bit ``name``."""
        if name not in self.status_bits:
            raise unknown_name(f"{self.name} status bit", name, self.status_bits)
        return 1 << self.status_bits[name]


def load_device_map(name: str, path: str | Path | None = None) -> DeviceMap:
    """Load the register map of device ``name`` (``spindle`` or ``actuator``).

    Args:
        name: Device table in the TOML file.
        path: TOML file; the shipped ``assets/hil/registers.toml`` when None.

    Returns:
        The validated map.
    """
    if name not in _MODBUS_DEVICES:
        raise unknown_name("Modbus device", name, _MODBUS_DEVICES)
    d = getattr(load_registers(path), name)

    def regs(rows) -> tuple[Register, ...]:
        return tuple(Register(r.name, r.address, r.type, r.scale, r.unit, r.interface) for r in rows)

    rated = {k: (float(v[0]), float(v[1])) for k, v in dataclasses.asdict(d.rated).items()}
    return DeviceMap(
        name,
        d.device_id,
        d.write_address,
        d.read_address,
        regs(d.command),
        regs(d.state),
        dataclasses.asdict(d.status_bits),
        rated,
        dataclasses.asdict(d.model),
    )


__all__ = ["DEFAULT_REGISTERS", "DeviceMap", "Register", "comm_timeouts_s", "load_device_map", "load_registers"]
