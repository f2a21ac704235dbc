"""Zero-copy interfaces: named float slots in memory the backend owns, claimed once as numpy views.

This is ros2_control's ``export_state_interfaces`` / ``LoanedStateInterface`` pattern: a
backend exports each state or command interface as a slot (an array and an index in memory
it owns and fills in ``read`` or consumes in ``write``); a controller claims the slots it
needs once, at configuration, as numpy views (``SlotTable.view``), and then reads and writes
them every cycle without a name lookup, a dict or an allocation. The MuJoCo plant backend
(``cell.hardware.plant_backend``) exports views straight into ``MjData``, so its boundary
costs nothing per step.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from cell.hardware.specs import InterfaceSpec
from models.errors import ConfigError, unknown_name


class Slot(NamedTuple):
    """One exported interface: its spec and where its value lives.

    Attributes:
        spec: Name, unit and meaning.
        array: 1-D float64 array owned by the backend.
        index: Position of the value in ``array``.
    """

    spec: InterfaceSpec
    array: np.ndarray
    index: int


class SlotTable:
    """The state or the command interfaces of a backend, by name."""

    def __init__(self, kind: str, slots: Iterable[Slot]):
        """Collect the slots.

        Args:
            kind: ``state`` or ``command`` (for messages).
            slots: The exported slots; names must be unique, arrays 1-D float64.
        """
        self.kind = kind
        self._slots: dict[str, Slot] = {}
        for s in slots:
            if s.spec.name in self._slots:
                raise ConfigError(f"{kind} interface {s.spec.name!r} is exported twice")
            if s.array.ndim != 1 or s.array.dtype != np.float64 or not 0 <= s.index < s.array.size:
                raise ConfigError(
                    f"{kind} interface {s.spec.name!r} needs a 1-D float64 array and an index inside it; "
                    f"got {s.array.dtype} {s.array.shape} at {s.index}"
                )
            self._slots[s.spec.name] = s

    @property
    def specs(self) -> tuple[InterfaceSpec, ...]:
        """The interfaces, in export order."""
        return tuple(s.spec for s in self._slots.values())

    @property
    def names(self) -> tuple[str, ...]:
        """The interface names, in export order."""
        return tuple(self._slots)

    def _slot(self, name: str) -> Slot:
        try:
            return self._slots[name]
        except KeyError:
            raise unknown_name(f"{self.kind} interface", name, self._slots) from None

    def view(self, *names: str) -> np.ndarray:
        """Claim the named interfaces as one writable numpy view, in the order given.

        The slots must lie in one array at equal spacing (e.g. six joint positions in a row,
        or a rotation matrix column); a view over them shares the backend's memory, so it
        reads the newest state and writes the command in place.

        Args:
            *names: Interface names, at least one.

        Returns:
            A view of shape (len(names),).
        """
        if not names:
            raise ConfigError(f"claim at least one {self.kind} interface; got none")
        slots = [self._slot(n) for n in names]
        base, first = slots[0].array, slots[0].index
        step = slots[1].index - first if len(slots) > 1 else 1
        for k, s in enumerate(slots):
            if s.array is not base or s.index != first + k * step or step <= 0:
                raise ConfigError(
                    f"{self.kind} interfaces {', '.join(names)} do not lie evenly spaced in one array; "
                    "claim them one by one"
                )
        return base[first : first + (len(slots) - 1) * step + 1 : step]

    def get(self, name: str) -> float:
        """Return one interface's value."""
        s = self._slot(name)
        return float(s.array[s.index])

    def set(self, name: str, value: float) -> None:
        """Set one interface's value."""
        s = self._slot(name)
        s.array[s.index] = value

    def snapshot(self) -> dict[str, float]:
        """Return every value by name (a copy; for logs and the dict-based boundary)."""
        return {n: float(s.array[s.index]) for n, s in self._slots.items()}


def slots(specs: Iterable[InterfaceSpec], array: np.ndarray, start: int = 0, step: int = 1) -> list[Slot]:
    """Export consecutive interfaces over ``array[start::step]``.

    Args:
        specs: The interfaces, in memory order.
        array: Backend memory, 1-D float64.
        start: Index of the first value.
        step: Spacing of the values.
    """
    return [Slot(spec, array, start + k * step) for k, spec in enumerate(specs)]
