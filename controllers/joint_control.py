"""Joint tracking for the arm: PID on the reference plus model-based gravity compensation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.robot_model import RobotModel
from models.errors import ConfigError


@dataclass(frozen=True)
class JointGains:
    """Joint-space gains, base to flange.

    Attributes:
        kp: Stiffness per joint [N m/rad], (6,).
        kd: Damping per joint [N m s/rad], (6,).
        ki: Integral gain per joint [N m/(rad s)], (6,): takes out the steady joint error
            that process forces (contact and friction at the disc) leave under PD.
        integral_limit_nm: Largest torque the integral term may contribute [N m], (6,).
    """

    kp: tuple[float, ...] = (6000.0, 6000.0, 4000.0, 1000.0, 1000.0, 600.0)
    kd: tuple[float, ...] = (150.0, 150.0, 100.0, 20.0, 20.0, 10.0)
    ki: tuple[float, ...] = (30000.0, 30000.0, 20000.0, 5000.0, 5000.0, 3000.0)
    integral_limit_nm: tuple[float, ...] = (40.0, 40.0, 40.0, 10.0, 10.0, 10.0)


class JointController:
    """tau = g(q) + Kp e + Ki int(e) + Kd (v_ref - v), e = q_ref - q, clipped to the limits.

    g(q) comes from the controller's own model (Pinocchio), including the tool at its
    measured stroke, as a real robot controller computes it; the integral term is clamped
    (anti-windup). Run at 500 Hz (dt = 2 ms).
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
        self._neg_i_limit = -self._i_limit
        self.robot = robot
        self._limit = robot.torque_limit.copy()
        self._neg_limit = -self._limit
        self._integral = np.zeros(6)
        self._e = np.zeros(6)

    def reset(self) -> None:
        """Clear the integral term."""
        self._integral[:] = 0.0

    def torque(self, q: np.ndarray, dq_arm: np.ndarray, q_ref: np.ndarray, v_ref: np.ndarray) -> np.ndarray:
        """One control step.

        Args:
            q: Measured full configuration (arm, stroke, spindle), (nq,).
            dq_arm: Measured arm joint velocities [rad/s], (6,).
            q_ref: Reference arm angles [rad], (6,).
            v_ref: Reference arm velocities [rad/s], (6,).

        Returns:
            Arm joint torques [N m], (6,), a new array.
        """
        e = np.subtract(q_ref, q[:6], out=self._e)
        i = self._integral
        i += self._ki_dt * e
        np.minimum(np.maximum(i, self._neg_i_limit, out=i), self._i_limit, out=i)
        tau = self.robot.gravity(q)[:6] + i
        tau += self.kp * e
        tau += self.kd * (v_ref - dq_arm)
        return np.minimum(np.maximum(tau, self._neg_limit, out=tau), self._limit, out=tau)
