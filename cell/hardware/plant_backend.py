"""The MuJoCo plant as a hardware backend: its motors and sensors as zero-copy interfaces."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np

from cell.hardware.interface import HardwareBackend
from cell.hardware.slots import SlotTable, slots
from cell.hardware.specs import InterfaceSpec, joint_names

_AXES = "xyz"

#: The robot model's configuration in MuJoCo's qpos order: arm angles, carriage, disc angle.
CONFIGURATION = (*(f"arm/{j}/position" for j in joint_names()), "arm/stroke/position", "arm/rotor/position")
ARM_VELOCITY = tuple(f"arm/{j}/velocity" for j in joint_names())
ARM_EFFORT = tuple(f"arm/{j}/effort" for j in joint_names())
FT_FORCE = tuple(f"ft_sensor/force.{a}" for a in _AXES)
TOOL_Z = tuple(f"tcp/rotation.{a}z" for a in _AXES)
"""The tool's z axis in the world: the third column of the TCP rotation."""
TCP_POSITION = tuple(f"tcp/position.{a}" for a in _AXES)


class SimulatedPlant(Protocol):
    """What the backend needs of a simulated cell (``cell.plant.CellPlant`` is one).

    Arrays are the simulator's own memory (1-D float64), indices are positions in them.
    """

    dt: float
    time_s: float
    qpos: np.ndarray
    qvel: np.ndarray
    sensordata: np.ndarray
    ctrl: np.ndarray
    tcp_pos: np.ndarray
    tcp_rot: np.ndarray
    arm_qpos_index: int
    arm_qvel_index: int
    qpos_index_stroke: int
    qpos_index_spindle: int
    sensor_index_force: int
    sensor_index_torque: int
    sensor_index_touch: int
    sensor_index_stroke: int
    sensor_index_spindle: int
    ctrl_index_arm: int
    ctrl_index_force: int
    ctrl_index_spindle: int

    def advance(self) -> None:
        """Advance one control period under the commands in ``ctrl``."""
        ...


class StepObserver(Protocol):
    """Something that looks at the plant after every control period (removal in the loop)."""

    def observe(self, plant) -> None:
        """Observe the plant after one step."""
        ...


class PlantBackend(HardwareBackend):
    """The simulated cell behind the boundary, at the level of its motors and sensors.

    State interfaces are views into ``MjData`` (joint coordinates and rates, sensor readings,
    the TCP frame), which MuJoCo fills as it steps, so ``read`` has nothing to copy. Command
    interfaces are views into ``MjData.ctrl`` (joint torques, the force actuator's valve
    force, the spindle motor torque); ``write`` advances the plant one control period under
    them and lets the removal hook observe the step. The same controllers drive it that
    would drive a torque-controlled cell: ``cell.loop.CellLoop`` runs against it through the
    base class's slot interface (``slot_tables``, ``read_slots``, ``write_slots``).

    State interfaces: ``arm/joint_k/position`` [rad] and ``arm/stroke/position`` [m],
    ``arm/rotor/position`` [rad] (the model's configuration, qpos order),
    ``arm/joint_k/velocity`` [rad/s], ``ft_sensor/force.{x,y,z}`` [N] and
    ``ft_sensor/torque.{x,y,z}`` [N m] (sensor frame), ``disc/contact_force`` [N] (touch
    sensor, the simulation's truth), ``actuator/position`` [m] (stroke sensor),
    ``spindle/velocity`` [rad/s] (speed sensor), ``tcp/position.{x,y,z}`` [m] and
    ``tcp/rotation.{x,y,z}{x,y,z}`` (row-major rotation of the tool frame). Sensor readings
    are MuJoCo's, taken at the start of the last MuJoCo step.

    Command interfaces: ``arm/joint_k/effort`` [N m], ``actuator/effort`` [N],
    ``spindle/effort`` [N m].
    """

    name = "plant"

    def __init__(self, plant: SimulatedPlant, removal: StepObserver | None = None):
        """Export the plant's interfaces.

        Args:
            plant: The simulated cell.
            removal: Removal in the loop, observing every step; None for none.
        """
        self.plant, self.removal = plant, removal
        self.dt = plant.dt
        """Control period: one ``write`` [s]."""
        q, v, s, u = plant.qpos, plant.qvel, plant.sensordata, plant.ctrl
        iq, iv = plant.arm_qpos_index, plant.arm_qvel_index

        def spec(name: str, unit: str, doc: str) -> InterfaceSpec:
            return InterfaceSpec(name, unit, doc)

        self.state = SlotTable(
            "state",
            [
                *slots([spec(n, "rad", "measured arm angle") for n in CONFIGURATION[:6]], q, iq),
                *slots([spec(CONFIGURATION[6], "m", "carriage coordinate")], q, plant.qpos_index_stroke),
                *slots([spec(CONFIGURATION[7], "rad", "disc angle")], q, plant.qpos_index_spindle),
                *slots([spec(n, "rad/s", "measured arm rate") for n in ARM_VELOCITY], v, iv),
                *slots([spec(n, "N", "sensor force, sensor frame") for n in FT_FORCE], s, plant.sensor_index_force),
                *slots(
                    [spec(f"ft_sensor/torque.{a}", "N m", "sensor moment, sensor frame") for a in _AXES],
                    s,
                    plant.sensor_index_torque,
                ),
                *slots(
                    [spec("disc/contact_force", "N", "simulated normal contact force")], s, plant.sensor_index_touch
                ),
                *slots([spec("actuator/position", "m", "stroke sensor")], s, plant.sensor_index_stroke),
                *slots([spec("spindle/velocity", "rad/s", "disc speed sensor")], s, plant.sensor_index_spindle),
                *slots([spec(n, "m", "tool-frame origin, world") for n in TCP_POSITION], plant.tcp_pos),
                *slots(
                    [spec(f"tcp/rotation.{r}{c}", "1", "tool-frame rotation, row-major") for r in _AXES for c in _AXES],
                    plant.tcp_rot,
                ),
            ],
        )
        self.command = SlotTable(
            "command",
            [
                *slots([spec(n, "N m", "arm joint torque") for n in ARM_EFFORT], u, plant.ctrl_index_arm),
                *slots([spec("actuator/effort", "N", "valve force command")], u, plant.ctrl_index_force),
                *slots([spec("spindle/effort", "N m", "spindle motor torque")], u, plant.ctrl_index_spindle),
            ],
        )

    def state_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return self.state.specs

    def command_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return self.command.specs

    @property
    def time_s(self) -> float:
        """Simulated time [s]."""
        return self.plant.time_s

    def slot_tables(self) -> tuple[SlotTable, SlotTable]:
        """Return the views into the simulator's memory: (state, command)."""
        return self.state, self.command

    def read_slots(self) -> None:
        """Refresh the state slots: nothing to do, MuJoCo wrote them in the last step."""

    def write_slots(self) -> None:
        """Apply the command slots for one control period and let the removal hook observe it."""
        self.plant.advance()
        if self.removal is not None:
            self.removal.observe(self.plant)

    def read(self, state: dict[str, float], now_s: float) -> None:
        state.update(self.state.snapshot())

    def write(self, command: Mapping[str, float], now_s: float) -> None:
        for name in self.command.names:
            if name in command:
                self.command.set(name, command[name])
        self.write_slots()
