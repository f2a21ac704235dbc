"""Modbus register maps of the fieldbus devices, loaded and validated from a TOML file."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from models.errors import ConfigError, SafetyLimitError, unknown_name

#: The shipped register maps.
DEFAULT_REGISTERS = Path(__file__).resolve().parents[2] / "assets" / "hil" / "registers.toml"

_TYPES = {"u16": (0, 0xFFFF), "i16": (-0x8000, 0x7FFF)}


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


def _registers(dev: str, kind: str, rows: object, start: int) -> tuple[Register, ...]:
    if not isinstance(rows, list) or not rows:
        raise ConfigError(f"{dev}.{kind} must be a non-empty list of registers")
    regs = []
    for i, row in enumerate(rows):
        where = f"{dev}.{kind}[{i}]"
        try:
            reg = Register(
                name=str(row["name"]),
                address=int(row["address"]),
                type=str(row["type"]),
                scale=float(row["scale"]),
                unit=str(row["unit"]),
                interface=str(row.get("interface", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where} needs name, address, type, scale, unit: {exc}") from exc
        if reg.type not in _TYPES:
            raise unknown_name(f"{where}.type", reg.type, _TYPES)
        if reg.address != start + i:
            raise ConfigError(f"{where}.address = {reg.address}; the block must be contiguous, expected {start + i}")
        if not reg.scale > 0:
            raise ConfigError(f"{where}.scale = {reg.scale!r} must be > 0")
        regs.append(reg)
    return tuple(regs)


def load_device_map(name: str, path: str | Path | None = None) -> DeviceMap:
    """Load the register map of device ``name`` (``spindle`` or ``actuator``).

    Args:
        name: Device table in the TOML file.
        path: TOML file; the shipped ``assets/hil/registers.toml`` when None.

    Returns:
        The validated map.
    """
    path = Path(path) if path is not None else DEFAULT_REGISTERS
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"cannot read register map {path}: {exc}") from exc
    if doc.get("format_version") != 1:
        raise ConfigError(f"{path}: format_version = {doc.get('format_version')!r}; expected 1")
    devices = {k: v for k, v in doc.items() if isinstance(v, dict)}
    if name not in devices:
        raise unknown_name("device", name, devices)
    d = devices[name]
    try:
        write_address = int(d["write_address"])
        read_address = int(d["read_address"])
        device_id = int(d.get("device_id", 1))
        rated = {k: (float(v[0]), float(v[1])) for k, v in d.get("rated", {}).items()}
        bits = {k: int(v) for k, v in d.get("status_bits", {}).items()}
        model = {k: float(v) for k, v in d.get("model", {}).items()}
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ConfigError(f"{path}: device {name!r} is malformed: {exc}") from exc
    command = _registers(name, "command", d.get("command"), write_address)
    state = _registers(name, "state", d.get("state"), read_address)
    names = [r.name for r in command]
    for required in ("control_word", "sequence"):
        if required not in names:
            raise ConfigError(f"{name}.command lacks the {required!r} register")
    for required in ("status_word", "sequence_echo"):
        if required not in [r.name for r in state]:
            raise ConfigError(f"{name}.state lacks the {required!r} register")
    if "fault" not in bits:
        raise ConfigError(f"{name}.status_bits lacks 'fault'")
    return DeviceMap(name, device_id, write_address, read_address, command, state, bits, rated, model)
