"""Names, units and meanings of the boundary's state and command interfaces."""

from __future__ import annotations

from dataclasses import dataclass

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
    """Link-health state interfaces every network backend publishes for its component.

    ``status`` is the device's status word, ``fault`` is 1 while the device reports a fault,
    ``fresh`` is 1 when a new readback arrived since the previous read, ``connected`` is 1
    while the transport is up, and ``answered_at`` is the monotonic time [s] at which the
    command that the newest fresh readback answers was sent: ``now - answered_at`` bounds the
    readback's age from above (the device sampled it after that command arrived), whatever
    delayed it, the device, the link or the controller's own loop.
    """
    return (
        InterfaceSpec(f"{component}/status", "1", "device status word"),
        InterfaceSpec(f"{component}/fault", "1", "1 while the device reports a fault"),
        InterfaceSpec(f"{component}/fresh", "1", "1 if new readback since the last read"),
        InterfaceSpec(f"{component}/connected", "1", "1 while the link is up"),
        InterfaceSpec(f"{component}/answered_at", "s", "send time of the command the readback answers"),
    )
