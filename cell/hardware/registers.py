"""Modbus register maps of the fieldbus devices, loaded and validated from a TOML file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, model_validator

from cell.hardware.validation import StrictModel, read_toml, validate
from models.errors import ConfigError, SafetyLimitError, unknown_name

#: The shipped register maps.
DEFAULT_REGISTERS = Path(__file__).resolve().parents[2] / "assets" / "hil" / "registers.toml"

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


# The file's schema: one strict model per table (unknown tables and keys are refused).
_Bit = Annotated[int, Field(ge=0, le=15)]
_Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
_Timeout = Annotated[float, Field(ge=0.005, le=10.0)]


class _Register(StrictModel):
    name: Annotated[str, Field(min_length=1)]
    address: Annotated[int, Field(ge=0, le=0xFFFF)]
    type: Literal["u16", "i16"]
    scale: _Positive
    unit: str
    interface: str = ""
    doc: str = ""


class _Bits(StrictModel):
    ready: _Bit
    enabled: _Bit
    at_setpoint: _Bit
    fault: _Bit
    command_rejected: _Bit
    comm_timeout: _Bit


class _SpindleBits(_Bits):
    ramping: _Bit


class _ActuatorBits(_Bits):
    end_of_stroke: _Bit


class _SpindleModel(StrictModel):
    accel_rpm_s: _Positive
    decel_rpm_s: _Positive
    comm_timeout_s: _Timeout


class _ActuatorModel(StrictModel):
    tau_s: _Positive
    stroke_m: _Positive
    speed_m_s: _Positive
    comm_timeout_s: _Timeout


_Range = Annotated[list[Annotated[float, Field(allow_inf_nan=False)]], Field(min_length=2, max_length=2)]


class _SpindleRated(StrictModel):
    speed_setpoint: _Range


class _ActuatorRated(StrictModel):
    force_setpoint: _Range


class _Device(StrictModel):
    description: str = ""
    device_id: Annotated[int, Field(ge=0, le=247)] = 1
    write_address: Annotated[int, Field(ge=0, le=0xFFFF)]
    read_address: Annotated[int, Field(ge=0, le=0xFFFF)]
    command: Annotated[list[_Register], Field(min_length=1)]
    state: Annotated[list[_Register], Field(min_length=1)]

    @model_validator(mode="after")
    def _blocks(self):
        for kind, rows, start in (
            ("command", self.command, self.write_address),
            ("state", self.state, self.read_address),
        ):
            for i, r in enumerate(rows):
                if r.address != start + i:
                    raise ValueError(
                        f"{kind}[{i}].address = {r.address}; the block must be contiguous from "
                        f"{'write' if kind == 'command' else 'read'}_address, expected {start + i}"
                    )
            names = [r.name for r in rows]
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ValueError(f"{kind} names register {dup[0]!r} twice")
        for kind, rows, required in (
            ("command", self.command, ("control_word", "sequence")),
            ("state", self.state, ("status_word", "sequence_echo")),
        ):
            for name in required:
                if name not in [r.name for r in rows]:
                    raise ValueError(f"{kind} lacks the {name!r} register")
        return self


class _SpindleDevice(_Device):
    status_bits: _SpindleBits
    rated: _SpindleRated
    model: _SpindleModel


class _ActuatorDevice(_Device):
    status_bits: _ActuatorBits
    rated: _ActuatorRated
    model: _ActuatorModel


class _ArmLink(StrictModel):
    description: str = ""
    comm_timeout_s: _Timeout


class RegistersFile(StrictModel):
    """The schema of ``assets/hil/registers.toml``: the two Modbus devices and the arm's link."""

    format_version: Literal[1]
    spindle: _SpindleDevice
    actuator: _ActuatorDevice
    arm: _ArmLink


def load_registers(path: str | Path | None = None) -> RegistersFile:
    """Read and validate the whole register file (``assets/hil/registers.toml`` when None).

    Errors name the file, the table and key, the value and what is allowed; an unknown table
    or key names the closest valid one.
    """
    path = Path(path) if path is not None else DEFAULT_REGISTERS
    return validate(RegistersFile, read_toml(path, "register maps"), str(path))


def comm_timeouts_s(path: str | Path | None = None) -> dict[str, float]:
    """Each device's own communication timeout [s]: without commands for this long it goes to its safe state."""
    doc = load_registers(path)
    return {
        "arm": doc.arm.comm_timeout_s,
        "spindle": doc.spindle.model.comm_timeout_s,
        "actuator": doc.actuator.model.comm_timeout_s,
    }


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

    rated = {k: (float(v[0]), float(v[1])) for k, v in d.rated.model_dump().items()}
    return DeviceMap(
        name,
        d.device_id,
        d.write_address,
        d.read_address,
        regs(d.command),
        regs(d.state),
        d.status_bits.model_dump(),
        rated,
        d.model.model_dump(),
    )
