"""The register file's schema (``assets/hil/registers.toml``): the Modbus devices' blocks and the arm's link.

Each table is a ``@schema`` dataclass (models.schema): every key declared once with its type,
range and unit, unknown tables and keys refused with the closest valid name, and each message
naming the file, the table and key (``spindle.command[1] (speed_setpoint).address``), the value
and what is allowed. ``cell.hardware.registers`` builds the run-time register maps from it.
"""

import dataclasses
from dataclasses import KW_ONLY
from pathlib import Path
from typing import ClassVar, Literal

from pydantic import model_validator

from models.schema import Count, Invalid, Name, Range, Real, Text, read_toml, schema, validate

DEFAULT_REGISTERS = Path(__file__).resolve().parents[2] / "assets" / "hil" / "registers.toml"
"""The shipped register file."""

Address = Count[0, 0xFFFF]
"""A Modbus register address."""
Bit = Count[0, 15]
"""A bit of the 16-bit status word."""
Timeout = Real[0.005, 10.0]
"""A device's own communication timeout [s]."""


@schema("register")
class RegisterSpec:
    """One ``[[<device>.command]]`` or ``[[<device>.state]]`` row: a 16-bit register."""

    name: Name
    """Register name, unique within its block."""
    address: Address
    """Modbus register address."""
    type: Literal["u16", "i16"]
    """``u16`` (0..65535) or ``i16`` (two's complement)."""
    scale: Real[1e-9, 1e6]
    """Engineering units per LSB."""
    unit: Name
    """Engineering unit (``1`` for words and flags)."""
    interface: Text = ""
    """Boundary interface it carries (``spindle/speed``), or empty."""
    doc: Text = ""
    """What it holds."""


@schema("status_bits")
class StatusBits:
    """``[<device>.status_bits]``: the status word's bit of each flag."""

    ready: Bit
    enabled: Bit
    at_setpoint: Bit
    fault: Bit
    command_rejected: Bit
    comm_timeout: Bit

    @model_validator(mode="after")
    def _distinct(self):
        seen: dict[int, str] = {}
        for f in dataclasses.fields(self):
            bit = getattr(self, f.name)
            if bit in seen:
                raise Invalid((f.name,), bit, f"{seen[bit]} has this bit too", "a bit of its own")
            seen[bit] = f.name
        return self


@schema("spindle.status_bits")
class SpindleBits(StatusBits):
    """The spindle drive's status bits."""

    ramping: Bit


@schema("actuator.status_bits")
class ActuatorBits(StatusBits):
    """The force actuator's status bits."""

    end_of_stroke: Bit


@schema("spindle.model")
class SpindleModel:
    """``[spindle.model]``: the emulated drive's dynamics and its own communication timeout."""

    accel_rpm_s: Real[1.0, 1e6]
    """Ramp-up limit [rpm/s]."""
    decel_rpm_s: Real[1.0, 1e6]
    """Ramp-down limit [rpm/s]."""
    comm_timeout_s: Timeout
    """Without a command block for this long the drive ramps down on its own [s]."""


@schema("actuator.model")
class ActuatorModel:
    """``[actuator.model]``: the emulated actuator's dynamics and its own communication timeout."""

    tau_s: Real[1e-4, 10.0]
    """First-order lag of the force loop [s]."""
    stroke_m: Real[1e-4, 1.0]
    """Piston stroke [m]."""
    speed_m_s: Real[1e-4, 10.0]
    """Free-air piston speed [m/s]."""
    comm_timeout_s: Timeout
    """Without a command block for this long the force set-point goes to zero [s]."""


@schema("spindle.rated")
class SpindleRated:
    """``[spindle.rated]``: what the drive accepts; it rejects a set-point outside."""

    speed_setpoint: Range[0.0, 1e6]
    """(low, high) speed set-point [rpm]."""


@schema("actuator.rated")
class ActuatorRated:
    """``[actuator.rated]``: what the actuator accepts; it rejects a set-point outside."""

    force_setpoint: Range[0.0, 1e6]
    """(low, high) force set-point [N]."""


ENCODABLE = {"u16": (0, 0xFFFF), "i16": (-0x8000, 0x7FFF)}
"""Raw range of each register type."""


@schema("device")
class DeviceSpec:
    """A Modbus device's table: its address, the command and state blocks.

    The blocks hold the registers the backend and the emulator use (``REGISTERS``, with the
    boundary interface each carries): the command block exactly those (the backend writes the
    whole block), the state block at least those; a further state register may carry an
    interface of the device's own (``spindle/...``) or none. Each device adds its
    ``status_bits``, ``rated`` (set-point ranges its registers must encode) and ``model``.
    """

    REGISTERS: ClassVar[dict[str, dict[str, str]]] = {}
    """Register names each block must hold, with the interface each carries (``""``: none)."""

    write_address: Address
    """First address of the command block."""
    read_address: Address
    """First address of the state block."""
    command: tuple[RegisterSpec, ...]
    """The command block, ``[[<device>.command]]`` rows at contiguous addresses."""
    state: tuple[RegisterSpec, ...]
    """The state block, ``[[<device>.state]]`` rows at contiguous addresses."""
    _: KW_ONLY
    description: Text = ""
    """What the device is."""
    device_id: Count[0, 247] = 1
    """Modbus unit id."""

    @model_validator(mode="after")
    def _blocks(self):
        device = type(self).__schema_table__
        for kind, base in (("command", "write_address"), ("state", "read_address")):
            rows, start, need = getattr(self, kind), getattr(self, base), self.REGISTERS[kind]
            names = [r.name for r in rows]
            for i, r in enumerate(rows):
                if r.address != start + i:
                    problem = f"the {kind} block must be contiguous from {base} = {start}"
                    raise Invalid((kind, i, "address"), r.address, problem, str(start + i))
                if r.name in names[:i]:
                    raise Invalid((kind, i, "name"), r.name, "another register of the block has this name", "unique")
                if kind == "command" and r.name not in need:
                    allowed = ", ".join(map(repr, need))
                    raise Invalid((kind, i, "name"), r.name, "the backend writes no such register", allowed)
                want = need.get(r.name)
                if want is not None and r.interface != want:
                    raise Invalid((kind, i, "interface"), r.interface, f"{r.name} carries {want!r}", repr(want))
                if want is None and r.interface and not r.interface.startswith(f"{device}/"):
                    allowed = f"empty or {device}/<quantity>"
                    raise Invalid((kind, i, "interface"), r.interface, f"not an interface of the {device}", allowed)
            for name in need:
                if name not in names:
                    allowed = "a block with " + ", ".join(map(repr, need))
                    raise Invalid((kind,), names, f"no register of the block has name {name!r}", allowed)
        self._rated_fits()
        return self

    def _rated_fits(self) -> None:
        """Refuse a rated range (``[<device>.rated]``) that the set-point's register cannot encode."""
        for key, (lo, hi) in dataclasses.asdict(self.rated).items():
            reg = next(r for r in self.command if r.name == key)
            low, high = (v * reg.scale for v in ENCODABLE[reg.type])
            for i, v in enumerate((lo, hi)):
                if not low <= v <= high:
                    problem = f"the {key} register ({reg.type}, scale {reg.scale:g}) cannot encode it"
                    raise Invalid(("rated", key, i), v, problem, f"a finite number in [{low:g}, {high:g}]")


@schema("spindle")
class SpindleDevice(DeviceSpec):
    """``[spindle]``: the spindle drive."""

    REGISTERS: ClassVar[dict[str, dict[str, str]]] = {
        "command": {"control_word": "spindle/enable", "speed_setpoint": "spindle/speed", "sequence": ""},
        "state": {
            "status_word": "spindle/status",
            "speed_actual": "spindle/speed",
            "sequence_echo": "",
            "fault_code": "",
        },
    }

    status_bits: SpindleBits
    """Bits of its status word."""
    rated: SpindleRated
    """Set-point ranges it accepts."""
    model: SpindleModel
    """Its emulator's dynamics and its own communication timeout."""


@schema("actuator")
class ActuatorDevice(DeviceSpec):
    """``[actuator]``: the force actuator."""

    REGISTERS: ClassVar[dict[str, dict[str, str]]] = {
        "command": {"control_word": "actuator/enable", "force_setpoint": "actuator/force", "sequence": ""},
        "state": {
            "status_word": "actuator/status",
            "force_actual": "actuator/force",
            "position_actual": "actuator/position",
            "sequence_echo": "",
            "fault_code": "",
        },
    }

    status_bits: ActuatorBits
    """Bits of its status word."""
    rated: ActuatorRated
    """Set-point ranges it accepts."""
    model: ActuatorModel
    """Its emulator's dynamics and its own communication timeout."""


@schema("arm")
class ArmLink:
    """``[arm]``: the arm controller's joint-stream link."""

    comm_timeout_s: Timeout
    """No valid command for this long (at least two controller periods): the arm holds still [s]."""
    description: Text = ""
    """What the link is."""


@schema("")
class RegistersFile:
    """The schema of ``assets/hil/registers.toml``: the two Modbus devices and the arm's link."""

    format_version: Count[1, 1]
    """Version of the file format."""
    spindle: SpindleDevice
    """The spindle drive."""
    actuator: ActuatorDevice
    """The force actuator."""
    arm: ArmLink
    """The arm's joint stream."""


def load_registers(path: str | Path | None = None) -> RegistersFile:
    """Read and validate the whole register file (``assets/hil/registers.toml`` when None).

    Errors name the file, the table and key, the value and what is allowed; an unknown table
    or key names the closest valid one.
    """
    p = Path(path) if path is not None else DEFAULT_REGISTERS
    return validate(RegistersFile, read_toml(p, "register"), f"register file {str(p)!r}")


def comm_timeouts_s(path: str | Path | None = None) -> dict[str, float]:
    """Each device's own communication timeout [s]: without commands for this long it goes to its safe state."""
    doc = load_registers(path)
    return {
        "arm": doc.arm.comm_timeout_s,
        "spindle": doc.spindle.model.comm_timeout_s,
        "actuator": doc.actuator.model.comm_timeout_s,
    }
