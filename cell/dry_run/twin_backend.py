"""In-process backend of the whole cell on the emulators' models (no network, no processes)."""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from cell.dry_run.emulators.devices import ForceActuatorModel, SpindleModel
from cell.dry_run.emulators.twin import FirstOrderJointTwin, JointTwin
from cell.dry_run.kinematics import HOME_Q
from cell.hardware.interface import HardwareBackend
from cell.hardware.registers import load_device_map
from cell.hardware.specs import InterfaceSpec, arm_command_specs, arm_state_specs, health_specs, joint_names

_Q = [f"arm/{j}/position" for j in joint_names()]
_QD = [f"arm/{j}/velocity" for j in joint_names()]


class TwinBackend(HardwareBackend):
    """The cell's three devices simulated in the calling process, advanced on ``write``.

    It exposes exactly the interfaces of the network backends (arm, spindle, actuator), so a
    controller or the dry run drives it unchanged. The arm can be the MuJoCo plant
    (``twin=MujocoJointTwin(q0)``); the spindle and the actuator are the emulators' models.
    """

    name = "twin"

    def __init__(self, twin: JointTwin | None = None, registers=None, now_s: float | None = None):
        """Build the simulated cell.

        Args:
            twin: Joint twin of the arm; a first-order twin at the home pose when None.
            registers: Register-map TOML whose ``model`` tables parameterise the devices.
            now_s: Start time [s] (monotonic); now when None.
        """
        now = time.monotonic() if now_s is None else now_s
        self.twin = twin or FirstOrderJointTwin(HOME_Q)
        sp = load_device_map("spindle", registers).model
        ac = load_device_map("actuator", registers).model
        self.spindle = SpindleModel(sp["accel_rpm_s"], sp["decel_rpm_s"], sp["comm_timeout_s"], now)
        self.actuator = ForceActuatorModel(ac["tau_s"], ac["stroke_m"], ac["speed_m_s"], ac["comm_timeout_s"], now)
        self.q_ref = np.array(self.twin.q, dtype=float)
        self.qd_ff = np.zeros(6)
        self.enabled = False
        self.t = now
        self.written_at = float("nan")
        """When the last command was applied [s]: every readback answers it."""

    def state_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return (
            *arm_state_specs(),
            InterfaceSpec("spindle/speed", "rpm", "spindle speed"),
            *health_specs("spindle"),
            InterfaceSpec("actuator/force", "N", "actuator force"),
            InterfaceSpec("actuator/position", "m", "piston stroke"),
            *health_specs("actuator"),
        )

    def command_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return (
            *arm_command_specs(),
            InterfaceSpec("spindle/enable", "1", "1 enables the drive"),
            InterfaceSpec("spindle/speed", "rpm", "speed set-point"),
            InterfaceSpec("actuator/enable", "1", "1 enables the actuator"),
            InterfaceSpec("actuator/force", "N", "force set-point"),
        )

    def read(self, state: dict[str, float], now_s: float) -> None:
        self.spindle.advance(now_s)
        self.actuator.advance(now_s)
        for i in range(6):
            state[_Q[i]] = float(self.twin.q[i])
            state[_QD[i]] = float(self.twin.qd[i])
        state["spindle/speed"] = self.spindle.speed
        state["actuator/force"] = self.actuator.force
        state["actuator/position"] = self.actuator.position
        for c, enabled in (
            ("arm", self.enabled),
            ("spindle", self.spindle.enabled),
            ("actuator", self.actuator.enabled),
        ):
            state[f"{c}/status"] = 2.0 if enabled else 0.0
            state[f"{c}/fault"] = 0.0
            state[f"{c}/fresh"] = 1.0
            state[f"{c}/connected"] = 1.0
            state[f"{c}/answered_at"] = self.written_at

    def write(self, command: Mapping[str, float], now_s: float) -> None:
        dt = max(0.0, now_s - self.t)
        self.t = self.written_at = now_s
        hold = not self.enabled
        self.twin.step(self.twin.q.copy() if hold else self.q_ref, np.zeros(6) if hold else self.qd_ff, dt)
        self.enabled = command["arm/enable"] >= 0.5
        if self.enabled:
            self.q_ref = np.fromiter((command[n] for n in _Q), float, 6)
            self.qd_ff = np.fromiter((command[n] for n in _QD), float, 6)
        self.spindle.command(command["spindle/enable"] >= 0.5, command["spindle/speed"], now_s)
        self.actuator.command(command["actuator/enable"] >= 0.5, command["actuator/force"], now_s)
