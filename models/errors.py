"""The one exception hierarchy of grindcell: every error a caller can provoke is a GrindcellError."""

from __future__ import annotations

from collections.abc import Iterable


class GrindcellError(Exception):
    """Base class of every error grindcell raises on bad input or unsafe requests."""


class ConfigError(GrindcellError, ValueError):
    """A configuration, task or command value is missing, of the wrong type or out of range."""


class UsageError(ConfigError):
    """A command-line argument is missing, unknown, of the wrong type or out of range.

    Attributes:
        usage: The subcommand's usage line, printed above the message.
    """

    def __init__(self, message: str, usage: str = ""):
        super().__init__(message)
        self.usage = usage


class CatalogueError(ConfigError):
    """A coating or sandpaper catalogue entry is unknown or invalid."""


class MeshError(GrindcellError, ValueError):
    """A surface mesh is unusable: wrong units, degenerate faces, bad normals or size."""


class UnreachablePose(GrindcellError):
    """A tool pose cannot be reached by the arm within its limits."""


class SafetyLimitError(GrindcellError, ValueError):
    """A command (force, speed, pose) lies outside the cell's safety limits."""


class RecordingError(GrindcellError):
    """An episode recording is missing, truncated or of another format version."""


class CheckpointError(GrindcellError):
    """A training checkpoint is missing, corrupt or does not match the requested run."""


class HardwareError(GrindcellError):
    """A hardware interface or device emulator failed or reported a fault."""


class SweepError(GrindcellError):
    """A sweep's job failed, or its workers could not be started or reached."""


class Interrupted(GrindcellError):
    """Ctrl-C or SIGTERM stopped a run at a clean point; the command exits 130.

    Attributes:
        kept: Files the run left complete (printed by the command line).
    """

    def __init__(self, message: str, kept=()):
        super().__init__(message)
        self.kept = tuple(kept)


def out_of_range(field: str, value: object, low: float, high: float, unit: str = "") -> ConfigError:
    """Build the standard out-of-range error.

    Args:
        field: Dotted name of the offending field, e.g. ``coating.TR-52.preston_k``.
        value: The value that arrived.
        low: Smallest allowed value.
        high: Largest allowed value.
        unit: Unit suffix for the message, e.g. ``"N"``.

    Returns:
        A ConfigError whose message names field, value and the allowed range.
    """
    u = f" {unit}" if unit else ""
    return ConfigError(f"{field} = {value!r}{u} is out of range; allowed [{low:g}, {high:g}]{u}")


def unknown_name(kind: str, name: object, known: Iterable[object]) -> CatalogueError:
    """Build the standard unknown-name error, listing the valid names sorted."""
    names = ", ".join(str(k) for k in sorted(known, key=str))
    return CatalogueError(f"unknown {kind} {name!r}; known: {names}")


def check_range(field: str, value: object, low: float, high: float, unit: str = "") -> float:
    """Return ``value`` as a finite float in ``[low, high]`` or raise a ConfigError naming it.

    Args:
        field: Dotted field name used in the message.
        value: Value to check; must be a real number (bool is refused).
        low: Smallest allowed value.
        high: Largest allowed value.
        unit: Unit suffix for the message.

    Returns:
        The value as float.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{field} = {value!r} must be a number in [{low:g}, {high:g}]")
    v = float(value)
    if not (low <= v <= high):  # also refuses NaN
        raise out_of_range(field, value, low, high, unit)
    return v
