"""Spindle speed loop: a PI controller on the measured disc speed driving the motor torque."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.joint_control import InterfaceView
from controllers.safety import SetpointLimits

SPEED = "spindle/velocity"
"""State interface of the disc speed sensor [rad/s]."""
EFFORT = "spindle/effort"
"""Command interface of the spindle motor torque [N m]."""


@dataclass(frozen=True)
class SpindleGains:
    """Speed-loop gains.

    Attributes:
        kp: Proportional gain [N m s/rad].
        ki: Integral gain [N m/rad].
        torque_limit_nm: Motor torque limit [N m].
    """

    kp: float = 0.05
    ki: float = 0.5
    torque_limit_nm: float = 3.0


COMMAND, INTEGRAL = 0, 1
"""Positions in ``SpindleController.state``: the speed command [rad/s], the integral of the error [rad]."""


@njit(cache=True)
def spindle_torque(speed_rad_s: float, state: np.ndarray, consts: np.ndarray) -> float:
    """One step of the PI speed loop with clamping anti-windup; advances the integral in ``state``.

    Args:
        speed_rad_s: Measured disc speed [rad/s].
        state: The loop's state, (2,): command [rad/s], integral [rad].
        consts: kp [N m s/rad], ki [N m/rad], torque limit [N m], control period [s].

    Returns:
        Motor torque [N m].
    """
    kp, ki, limit, dt = consts[0], consts[1], consts[2], consts[3]
    e = state[COMMAND] - speed_rad_s
    u = kp * e + ki * state[INTEGRAL]
    if -limit < u < limit or (u > 0.0) != (e > 0.0):
        state[INTEGRAL] += e * dt
    return min(limit, max(-limit, u))


class SpindleController:
    """PI speed loop with clamping anti-windup: tau = kp e + ki int(e), |tau| <= limit.

    The law is ``spindle_torque``, a compiled function of the state array ``state`` (command,
    integral) and the constants ``consts``: the simulated cell's compiled control cycle
    (``cell.fast_cycle``) runs the same function on the same arrays.
    """

    def __init__(self, dt: float, gains: SpindleGains | None = None, limits: SetpointLimits | None = None):
        """Build the loop.

        Args:
            dt: Control period [s].
            gains: Loop gains; defaults to SpindleGains().
            limits: Safety limits the speed command is checked against.
        """
        self.dt = float(dt)
        self.gains = gains or SpindleGains()
        self.limits = limits or SetpointLimits()
        g = self.gains
        self.consts = np.array([g.kp, g.ki, g.torque_limit_nm, self.dt], dtype=float)
        """What ``spindle_torque`` reads: kp, ki, torque limit, control period."""
        self.state = np.zeros(2)
        """The loop's state: command [rad/s], integral [rad] (positions COMMAND, INTEGRAL)."""
        self._views: tuple = ()

    @property
    def command_rad_s(self) -> float:
        """Speed command [rad/s]."""
        return float(self.state[COMMAND])

    @command_rad_s.setter
    def command_rad_s(self, value: float) -> None:
        self.state[COMMAND] = value

    def state_interfaces(self) -> tuple[str, ...]:
        """Names of the state interfaces ``control`` reads: the disc speed."""
        return (SPEED,)

    def command_interfaces(self) -> tuple[str, ...]:
        """Names of the command interfaces ``control`` writes: the motor torque."""
        return (EFFORT,)

    def assign(self, state: InterfaceView, command: InterfaceView) -> None:
        """Claim the interfaces of the hardware boundary, once.

        Args:
            state: Claims state interfaces as a view, ``state(*names)``.
            command: Claims command interfaces as a view, ``command(*names)``.
        """
        self._views = (state(SPEED), command(EFFORT))

    def control(self) -> None:
        """One control step on the assigned interfaces (see ``torque``)."""
        speed, tau = self._views
        tau[0] = self.torque(speed.item())

    def set_speed(self, spindle_rpm: float) -> None:
        """Command a spindle speed [rpm], refused outside the safety limits."""
        self.command_rad_s = self.limits.check_spindle(spindle_rpm) * (2.0 * math.pi / 60.0)

    def stop(self) -> None:
        """Command zero speed (always allowed)."""
        self.command_rad_s = 0.0

    def torque(self, speed_rad_s: float) -> float:
        """One control step.

        Args:
            speed_rad_s: Measured disc speed [rad/s].

        Returns:
            Motor torque [N m].
        """
        return spindle_torque(float(speed_rad_s), self.state, self.consts)
