"""The ros2_control-style hardware boundary: named state and command interfaces, read/write."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Protocol

from models.errors import ConfigError, HardwareError, unknown_name

#: Arm joints driven over the joint stream (a 6-DOF arm).
NUM_JOINTS = 6


def joint_names(n: int = NUM_JOINTS) -> tuple[str, ...]:
    """Return the joint names ``joint_1`` .. ``joint_n``."""
    return tuple(f"joint_{k + 1}" for k in range(n))


@dataclass(frozen=True)
class InterfaceSpec:
    """One named state or command interface, ``<component>/<quantity>``.

    Attributes:
        name: Full interface name, e.g. ``arm/joint_1/position``.
        unit: Unit of the value, e.g. ``rad``, ``N``, ``rpm``, ``1`` for words and flags.
        doc: One line saying what the value is.
    """

    name: str
    unit: str
    doc: str = ""


def arm_state_specs(n: int = NUM_JOINTS) -> tuple[InterfaceSpec, ...]:
    """State interfaces of the arm: joint positions and velocities, status and link health."""
    specs = []
    for j in joint_names(n):
        specs.append(InterfaceSpec(f"arm/{j}/position", "rad", f"measured {j} angle"))
        specs.append(InterfaceSpec(f"arm/{j}/velocity", "rad/s", f"measured {j} rate"))
    return (*specs, *health_specs("arm"))


def arm_command_specs(n: int = NUM_JOINTS) -> tuple[InterfaceSpec, ...]:
    """Command interfaces of the arm: joint position references, velocity feed-forward, enable."""
    specs = []
    for j in joint_names(n):
        specs.append(InterfaceSpec(f"arm/{j}/position", "rad", f"{j} reference"))
        specs.append(InterfaceSpec(f"arm/{j}/velocity", "rad/s", f"{j} feed-forward"))
    return (*specs, InterfaceSpec("arm/enable", "1", "1 enables motion"))


def health_specs(component: str) -> tuple[InterfaceSpec, ...]:
    """Link-health state interfaces every backend publishes for its component.

    ``status`` is the device's status word, ``fault`` is 1 while the device reports a fault,
    ``fresh`` is 1 when a new readback arrived since the previous read, ``connected`` is 1
    while the transport is up.
    """
    return (
        InterfaceSpec(f"{component}/status", "1", "device status word"),
        InterfaceSpec(f"{component}/fault", "1", "1 while the device reports a fault"),
        InterfaceSpec(f"{component}/fresh", "1", "1 if new readback since the last read"),
        InterfaceSpec(f"{component}/connected", "1", "1 while the link is up"),
    )


class HardwareBackend:
    """One hardware component behind the boundary (ros2_control ``SystemInterface``).

    Subclasses declare their interfaces and implement ``read`` and ``write``; ``read``
    must never block longer than a small fraction of the control period: network backends
    hand the newest sample they hold and report ``<component>/fresh`` = 0 when nothing new
    came in.
    """

    name: str = "backend"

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
