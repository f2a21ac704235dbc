"""The ros2_control-style hardware boundary: named state and command interfaces, read/write."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from typing import Protocol

import numpy as np

from cell.hardware.slots import SlotTable, slots
from cell.hardware.specs import InterfaceSpec
from models.errors import ConfigError, HardwareError, unknown_name


class HardwareBackend:
    """One hardware component behind the boundary (ros2_control ``SystemInterface``).

    Two ways to use a backend, both declared here:

    - the set-point level, ``read(state, now_s)`` / ``write(command, now_s)`` on maps by
      interface name (the dry run, against network devices); ``read`` must never block
      longer than a small fraction of the control period: network backends hand the newest
      sample they hold and report ``<component>/fresh`` = 0 when nothing new came in;
    - the zero-copy level, ``slot_tables()`` once, then ``read_slots()`` / ``write_slots()``
      every cycle, with controllers holding numpy views of the slots (``cell.loop.CellLoop``).
      A backend that owns its memory (the MuJoCo plant) exports views into it; by default a
      backend serves its dict interfaces through a buffer of its own, read and written at
      the monotonic clock.

    Subclasses declare their interfaces and implement ``read`` and ``write``.
    """

    name: str = "backend"
    dt: float | None = None
    """Period one ``write_slots`` advances a simulated backend [s]; None for real-time hardware."""
    _tables: tuple[SlotTable, SlotTable] | None = None

    def state_interfaces(self) -> tuple[InterfaceSpec, ...]:
        """Return the state interfaces this backend fills on ``read``."""
        raise NotImplementedError

    def command_interfaces(self) -> tuple[InterfaceSpec, ...]:
        """Return the command interfaces this backend takes on ``write``."""
        raise NotImplementedError

    def connect(self) -> None:
        """Open the link to the device; a no-op by default."""

    def close(self) -> None:
        """Close the link to the device; a no-op by default; safe to call twice."""

    def read(self, state: dict[str, float], now_s: float) -> None:
        """Fill this backend's entries of ``state`` with the newest readback.

        Args:
            state: The shared state map, updated in place.
            now_s: Monotonic time of the cycle [s].
        """
        raise NotImplementedError

    def write(self, command: Mapping[str, float], now_s: float) -> None:
        """Send this backend's entries of ``command`` to the device.

        Args:
            command: The checked command map (already passed the safety supervisor).
            now_s: Monotonic time of the cycle [s].
        """
        raise NotImplementedError

    @property
    def time_s(self) -> float:
        """The backend's clock [s]: monotonic time by default, simulated time for a simulation."""
        return time.monotonic()

    def slot_tables(self) -> tuple[SlotTable, SlotTable]:
        """Return the (state, command) slot tables; controllers claim views of them once.

        By default they lie over two buffers of this object, which ``read_slots`` fills from
        ``read`` and ``write_slots`` hands to ``write``.
        """
        if self._tables is None:
            st, cm = self.state_interfaces(), self.command_interfaces()
            self._state_memory, self._command_memory = np.zeros(len(st)), np.zeros(len(cm))
            self._state_map: dict[str, float] = dict.fromkeys((s.name for s in st), 0.0)
            self._tables = (
                SlotTable("state", slots(st, self._state_memory)),
                SlotTable("command", slots(cm, self._command_memory)),
            )
        return self._tables

    def read_slots(self) -> None:
        """Refresh the state slots with the newest readback (before the controllers run)."""
        state, _ = self.slot_tables()
        self.read(self._state_map, self.time_s)
        self._state_memory[:] = [self._state_map[n] for n in state.names]

    def write_slots(self) -> None:
        """Apply the command slots (after the controllers ran)."""
        _, command = self.slot_tables()
        self.write(dict(zip(command.names, self._command_memory.tolist())), self.time_s)

    def __enter__(self) -> HardwareBackend:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class CompositeBackend(HardwareBackend):
    """Several backends seen as one; interface names must not clash."""

    name = "composite"

    def __init__(self, backends: Iterable[HardwareBackend]):
        """Build the composite.

        Args:
            backends: The component backends, read and written in this order.
        """
        self.backends = tuple(backends)
        if not self.backends:
            raise ConfigError("CompositeBackend needs at least one backend; got none")
        for kind in ("state", "command"):
            seen: dict[str, str] = {}
            for b in self.backends:
                specs = b.state_interfaces() if kind == "state" else b.command_interfaces()
                for s in specs:
                    if s.name in seen:
                        raise ConfigError(
                            f"{kind} interface {s.name!r} is claimed by both {seen[s.name]!r} and {b.name!r}"
                        )
                    seen[s.name] = b.name

    def state_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return tuple(s for b in self.backends for s in b.state_interfaces())

    def command_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return tuple(s for b in self.backends for s in b.command_interfaces())

    def backend(self, name: str) -> HardwareBackend:
        """Return the component backend called ``name``."""
        for b in self.backends:
            if b.name == name:
                return b
        raise unknown_name("backend", name, [b.name for b in self.backends])

    def connect(self) -> None:
        done = []
        try:
            for b in self.backends:
                b.connect()
                done.append(b)
        except BaseException:
            for b in done:
                b.close()
            raise

    def close(self) -> None:
        for b in self.backends:
            b.close()

    def read(self, state: dict[str, float], now_s: float) -> None:
        for b in self.backends:
            b.read(state, now_s)

    def write(self, command: Mapping[str, float], now_s: float) -> None:
        for b in self.backends:
            b.write(command, now_s)


class CommandFilter(Protocol):
    """What the boundary asks of a safety supervisor."""

    def check(
        self, command: Mapping[str, float], state: Mapping[str, float], cycle: int, t_s: float
    ) -> dict[str, float]:
        """Return the command that may go on the wire."""
        ...


class HardwareInterface:
    """The boundary controllers talk to: ``read()`` the state, ``write()`` commands.

    Every command goes through the safety supervisor before it reaches a backend, so a
    value outside the cell's limits can never be sent on the wire. This is the set-point
    level of the cell (joint references, force set-point, spindle speed, enables), where the
    network devices close their own loops. One level down, a backend may also export its
    interfaces as zero-copy slots (``cell.hardware.slots``): the MuJoCo plant does
    (``cell.hardware.plant_backend``), and the cell's joint, force and spindle controllers
    run against those in ``cell.loop.CellLoop`` and in the MuJoCo twin of the arm emulator.
    """

    def __init__(self, backend: HardwareBackend, supervisor: CommandFilter):
        """Wrap a backend.

        Args:
            backend: The hardware (a CompositeBackend of network backends, or the plant).
            supervisor: The safety supervisor every command passes through.
        """
        self.backend = backend
        self.supervisor = supervisor
        self.state_specs = backend.state_interfaces()
        self.command_specs = backend.command_interfaces()
        self.state: dict[str, float] = {s.name: 0.0 for s in self.state_specs}
        self.last_command: dict[str, float] = {s.name: 0.0 for s in self.command_specs}
        self._command_names = frozenset(self.last_command)

    def read(self, now_s: float) -> dict[str, float]:
        """Read every backend and return the state map (shared, do not keep a reference).

        Args:
            now_s: Monotonic time of the cycle [s].
        """
        self.backend.read(self.state, now_s)
        return self.state

    def check(self, command: Mapping[str, float], cycle: int, now_s: float) -> dict[str, float]:
        """Return what the supervisor lets through of ``command``, without sending it.

        Args:
            command: Requested values by command interface name; missing names keep their
                last value.
            cycle: Index of the control cycle.
            now_s: Monotonic time of the cycle [s].
        """
        if not self._command_names.issuperset(command):
            unknown = sorted(set(command) - self._command_names)
            raise unknown_name("command interface", unknown[0], self._command_names)
        full = self.last_command.copy()
        full.update(command)
        return self.supervisor.check(full, self.state, cycle, now_s)

    def send(self, sent: Mapping[str, float], now_s: float) -> None:
        """Send a command map returned by ``check`` to the backends.

        Args:
            sent: The checked command.
            now_s: Monotonic time of the cycle [s].
        """
        try:
            self.backend.write(sent, now_s)
        except OSError as exc:
            raise HardwareError(f"write failed on the hardware link: {exc}") from exc
        self.last_command = sent.copy() if isinstance(sent, dict) else dict(sent)

    def write(self, command: Mapping[str, float], cycle: int, now_s: float) -> dict[str, float]:
        """Check ``command`` with the supervisor and send what it lets through.

        Args:
            command: Requested values by command interface name; missing names keep their
                last value.
            cycle: Index of the control cycle.
            now_s: Monotonic time of the cycle [s].

        Returns:
            The command map actually sent.
        """
        sent = self.check(command, cycle, now_s)
        self.send(sent, now_s)
        return sent
