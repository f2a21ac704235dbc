"""The MuJoCo joint twin: the cell's plant behind the arm emulator, under the controller's joint loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from cell.plant import CellPlant
from cell.scene import SceneConfig, build_scene
from controllers.joint_control import JointController
from controllers.robot_model import controller_model
from models.errors import ConfigError

MAX_CATCH_UP_S = 0.1
"""Longest stretch of wall time one ``step`` simulates [s]; a longer gap (start-up, a stalled
controller) is simulated as this much hold, the rest dropped (the arm holds meanwhile)."""
TWIN_CABIN_VERTICES = 5000
"""Fewest vertices of the twin's cabin surface (the dry run keeps a standoff: no contact)."""


class MujocoJointTwin:
    """The arm of ``cell.plant.CellPlant`` tracking GJS1 references as the cell's robot does.

    Each plant step (``plant.dt``, 2 ms) runs the cell's joint loop
    ``controllers.joint_control.JointController`` (PID plus Pinocchio gravity compensation)
    against the plant through the same hardware boundary as ``cell.loop.CellLoop``
    (``cell.hardware.plant_backend.PlantBackend``: ``read_slots``, ``control(q_ref, qd_ff)``,
    ``write_slots``),
    so the twin's arm is driven by the episode's own controller code. The force actuator
    and spindle get no command (zero force and torque: GJS1 carries joint references only; the
    Modbus emulators model those devices), so the carriage rests on an end stop.

    ``step(q_ref, qd_ff, dt)`` simulates ``dt`` of plant time: it keeps the plant clock on the
    caller's clock by running as many whole plant steps as bring the plant time nearest to the
    summed ``dt`` (one command every 2 ms is one plant step; a command 4 ms late is two, held
    on the previous references as the emulator asks). So the emulator, called once per
    received command with the wall time since the previous one, serves the plant at wall-clock
    pace.
    """

    def __init__(self, q0, scene=None, robot=None):
        """Build the plant at rest in ``q0``.

        Args:
            q0: Initial arm joint angles (6,) [rad].
            scene: A ``cell.scene.CellScene``; a cell with a small cabin mesh when None.
            robot: The controller's ``RobotModel``; built from the MJCF when None.
        """
        q = np.array(q0, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ConfigError(f"twin q0 must be 6 finite angles [rad]; got {q.tolist()}")
        if scene is None:
            scene = build_scene(replace(SceneConfig(), min_vertices=TWIN_CABIN_VERTICES, visual_mesh=False))
        self.robot = robot or controller_model()
        self.plant = CellPlant(scene)
        self.plant.reset(q)
        self.hardware = self.plant.backend()
        self.joint = JointController(self.robot, dt=self.plant.dt)
        state, command = self.hardware.slot_tables()
        self.joint.assign(state.view, command.view)
        self._clock_s = 0.0
        self.plant_steps = 0

    @property
    def q(self) -> np.ndarray:
        """Measured arm joint positions (6,) [rad] (a copy)."""
        return self.plant.q_arm.copy()

    @property
    def qd(self) -> np.ndarray:
        """Measured arm joint velocities (6,) [rad/s] (a copy)."""
        return self.plant.dq_arm.copy()

    @property
    def time_s(self) -> float:
        """Plant time [s]."""
        return self.plant.time_s

    @property
    def contact_force_n(self) -> float:
        """Simulated disc contact force [N]: zero all along a dry run at a standoff."""
        return self.plant.contact_force_n

    def step(self, q_ref: np.ndarray, qd_ff: np.ndarray, dt: float) -> None:
        """Advance the plant by ``dt`` [s] under references ``q_ref`` [rad], ``qd_ff`` [rad/s]."""
        plant = self.plant
        self._clock_s += min(max(float(dt), 0.0), MAX_CATCH_UP_S)
        n = int(np.floor((self._clock_s - self.plant_steps * plant.dt) / plant.dt + 0.5))
        q_ref = np.asarray(q_ref, dtype=float)
        qd_ff = np.asarray(qd_ff, dtype=float)
        hw, joint = self.hardware, self.joint
        for _ in range(max(n, 0)):
            hw.read_slots()
            joint.control(q_ref, qd_ff)
            hw.write_slots()
            self.plant_steps += 1


def mujoco_twin(q0) -> MujocoJointTwin:
    """Factory of the arm emulator's ``--twin mujoco`` (``factory(q0)``, see ``twin.make_twin``)."""
    return MujocoJointTwin(q0)
