"""Joint tracking for the arm: PID on the reference plus model-based gravity compensation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.robot_model import RobotModel
from models.errors import ConfigError

ARM_JOINTS = tuple(f"joint_{k}" for k in range(1, 7))
"""Arm joint names at the hardware boundary, base to flange."""
CONFIGURATION = (*(f"arm/{j}/position" for j in ARM_JOINTS), "arm/stroke/position", "arm/rotor/position")
"""State interfaces of the robot model's configuration: arm angles, carriage, disc angle."""
VELOCITY = tuple(f"arm/{j}/velocity" for j in ARM_JOINTS)
"""State interfaces of the arm joint rates [rad/s]."""
EFFORT = tuple(f"arm/{j}/effort" for j in ARM_JOINTS)
"""Command interfaces of the arm joint torques [N m]."""

InterfaceView = Callable[..., np.ndarray]
"""``view(*names)``: claims interfaces of the hardware boundary as one numpy view."""


@dataclass(frozen=True)
class JointGains:
    """Joint-space gains, base to flange.

    Attributes:
        kp: Stiffness per joint [N m/rad], (6,).
        kd: Damping per joint [N m s/rad], (6,).
        ki: Integral gain per joint [N m/(rad s)], (6,): takes out the steady joint error
            that process forces (contact and friction at the disc) leave under PD.
        integral_limit_nm: Largest torque the integral term may contribute [N m], (6,). The
            wrist's must hold the process load: 65 N on the pad and its friction, some 15-20 cm
            from the wrist axes, take 10-15 N m (at a 10 N m clamp the tool sat 1.2 mm off the
            line at 65 N).
    """

    kp: tuple[float, ...] = (6000.0, 6000.0, 4000.0, 1000.0, 1000.0, 600.0)
    kd: tuple[float, ...] = (150.0, 150.0, 100.0, 20.0, 20.0, 10.0)
    ki: tuple[float, ...] = (30000.0, 30000.0, 20000.0, 5000.0, 5000.0, 3000.0)
    integral_limit_nm: tuple[float, ...] = (60.0, 60.0, 60.0, 25.0, 25.0, 25.0)


@njit(cache=True)
def pid_torques(q, dq, q_ref, v_ref, g, integral, gains, tau) -> None:
    """One step of the joint law (see ``JointController``), joint by joint; advances ``integral``.

    Args:
        q: Measured configuration, the arm's angles first [rad], (>= 6,).
        dq: Measured arm rates [rad/s], (6,).
        q_ref: Reference arm angles [rad], (6,).
        v_ref: Reference arm rates [rad/s], (6,).
        g: Gravity torques of the model at q [N m], (>= 6,).
        integral: The clamped integral terms [N m], (6,).
        gains: Rows ki dt, integral bound, kp, kd, torque bound, (5, 6).
        tau: Where the torques are written [N m], (6,).
    """
    for j in range(6):
        e = q_ref[j] - q[j]
        i = integral[j] + gains[0, j] * e
        bound = gains[1, j]
        i = bound if i > bound else -bound if i < -bound else i
        integral[j] = i
        t = g[j] + i + gains[2, j] * e + gains[3, j] * (v_ref[j] - dq[j])
        lim = gains[4, j]
        tau[j] = lim if t > lim else -lim if t < -lim else t


class JointController:
    """tau = g(q) + Kp e + Ki int(e) + Kd (v_ref - v), e = q_ref - q, clipped to the limits.

    g(q) comes from the controller's own model (Pinocchio), including the tool at its
    measured stroke, as a real robot controller computes it; the integral term is clamped
    (anti-windup). Run at 500 Hz (dt = 2 ms). The law is ``pid_torques``, a compiled
    function of the integral and gain arrays, joint by joint in the order of the formula
    above (for six joints a vectorised numpy step costs more in calls than its arithmetic);
    the simulated cell's compiled control cycle (``cell.fast_cycle``) runs the same function
    on the same arrays.
    """

    def __init__(self, robot: RobotModel, gains: JointGains | None = None, dt: float = 0.002):
        """Build the controller.

        Args:
            robot: The controller's robot model.
            gains: Joint gains; defaults to JointGains().
            dt: Control period [s].
        """
        g = gains or JointGains()
        arrays = [np.asarray(x, dtype=float) for x in (g.kp, g.kd, g.ki, g.integral_limit_nm)]
        if any(a.shape != (6,) for a in arrays):
            raise ConfigError(f"joint gains need 6 values each, got {[a.shape for a in arrays]}")
        if list(robot.arm_q) != list(range(6)) or list(robot.arm_v) != list(range(6)):
            raise ConfigError("the arm joints must come first in the configuration")
        self.kp, self.kd, ki, self._i_limit = arrays
        self._ki_dt = ki * float(dt)
        self.robot = robot
        self._limit = robot.torque_limit.copy()
        self.gains = np.array([self._ki_dt, self._i_limit, self.kp, self.kd, self._limit[:6]], dtype=float)
        """What ``pid_torques`` reads, per joint: ki dt, integral bound, kp, kd, torque bound, (5, 6)."""
        self.integral = np.zeros(6)
        """The clamped integral terms [N m], (6,)."""
        self._q: np.ndarray | None = None
        self._dq: np.ndarray | None = None
        self._tau: np.ndarray | None = None

    def state_interfaces(self) -> tuple[str, ...]:
        """Names of the state interfaces ``control`` reads: the configuration, then the arm rates."""
        return (*CONFIGURATION, *VELOCITY)

    def command_interfaces(self) -> tuple[str, ...]:
        """Names of the command interfaces ``control`` writes: the arm joint torques."""
        return EFFORT

    def assign(self, state: InterfaceView, command: InterfaceView) -> None:
        """Claim the interfaces of the hardware boundary, once (ros2_control's ``assign_interfaces``).

        Args:
            state: Claims state interfaces as a view, ``state(*names)``.
            command: Claims command interfaces as a view, ``command(*names)``.
        """
        q = state(*CONFIGURATION)
        if q.shape != (self.robot.model.nq,):
            raise ConfigError(f"the robot model has {self.robot.model.nq} coordinates; the boundary {q.shape[0]}")
        self._q, self._dq, self._tau = q, state(*VELOCITY), command(*EFFORT)

    @property
    def configuration(self) -> np.ndarray:
        """The assigned view of the measured configuration (arm, carriage, disc): what the gravity model reads."""
        if self._q is None:
            raise ConfigError("the joint controller has no interfaces yet; call assign first")
        return self._q

    def reset(self) -> None:
        """Clear the integral term."""
        self.integral[:] = 0.0

    def control(self, q_ref, v_ref) -> None:
        """One control step on the assigned interfaces: read q and dq, write the torques.

        Args:
            q_ref: Reference arm angles [rad], (6,) (an array or a list of floats).
            v_ref: Reference arm velocities [rad/s], (6,).
        """
        q = self._q
        g = self.robot.gravity(q)
        pid_torques(q, self._dq, _floats(q_ref), _floats(v_ref), g, self.integral, self.gains, self._tau)

    def torque(
        self, q: np.ndarray, dq_arm: np.ndarray, q_ref: np.ndarray, v_ref: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """One control step.

        Args:
            q: Measured full configuration (arm, stroke, spindle), (nq,).
            dq_arm: Measured arm joint velocities [rad/s], (6,).
            q_ref: Reference arm angles [rad], (6,).
            v_ref: Reference arm velocities [rad/s], (6,).
            out: Array the torques are written to, (6,); a new one when None.

        Returns:
            Arm joint torques [N m], (6,): ``out`` or a new array.
        """
        q = np.asarray(q, dtype=float)
        tau = np.empty(6) if out is None else out
        dq = _floats(dq_arm)
        pid_torques(q, dq, _floats(q_ref), _floats(v_ref), self.robot.gravity(q), self.integral, self.gains, tau)
        return tau


def _floats(x) -> np.ndarray:
    """``x`` as a float64 array (no copy when it is one)."""
    return x if type(x) is np.ndarray and x.dtype == np.float64 else np.asarray(x, dtype=float)
