"""Dynamics of the emulated fieldbus devices: spindle drive ramp and force-actuator lag."""

from __future__ import annotations

import math

FAULT_NONE, FAULT_INJECTED, FAULT_REQUEST, FAULT_COMM = 0, 1, 2, 3


class _CommandedDevice:
    """What both devices share: set-point, enable, fault code and the command timeout.

    Without a command block for ``comm_timeout_s`` the device goes to its safe state on its
    own (its target becomes zero), from that instant exactly: ``advance`` integrates up to it
    under the set-point and from it under zero. Subclasses define ``_integrate(dt, target)``,
    which moves their state over ``dt`` [s] towards ``target``.
    """

    def __init__(self, comm_timeout_s: float, now_s: float):
        self.comm_timeout = comm_timeout_s
        self.setpoint = 0.0
        self.enabled = False
        self.fault_code = FAULT_NONE
        self.t = now_s
        self.last_cmd_t = now_s

    def timed_out(self, now_s: float | None = None) -> bool:
        """True when no command came for longer than the timeout (at ``now_s``, or the model's time)."""
        return (self.t if now_s is None else now_s) - self.last_cmd_t > self.comm_timeout

    def _target(self, timed_out: bool) -> float:
        return self.setpoint if (self.enabled and not timed_out and not self.fault_code) else 0.0

    def target(self) -> float:
        """Return the set-point the device regulates to (0 when disabled, faulted or timed out)."""
        return self._target(self.timed_out())

    def advance(self, now_s: float) -> None:
        """Advance the state to ``now_s`` [s], going to the safe state at the timeout instant."""
        t_out = self.last_cmd_t + self.comm_timeout
        if self.t < t_out < now_s:
            self._integrate(t_out - self.t, self._target(False))
            self.t = t_out
        if now_s > self.t:
            self._integrate(now_s - self.t, self._target(now_s > t_out))
            self.t = now_s

    def _integrate(self, dt: float, target: float) -> None:
        raise NotImplementedError

    def command(self, enable: bool, setpoint: float, now_s: float) -> None:
        """Apply a command block at ``now_s`` [s]."""
        self.advance(now_s)
        self.enabled, self.setpoint, self.last_cmd_t = enable, setpoint, now_s


class SpindleModel(_CommandedDevice):
    """A spindle drive: the speed slews to the set-point within ramp limits.

    Like the actuator it is advanced lazily to the time of each request (closed form over
    the elapsed interval), so an idle emulator costs no CPU.

    ``dn/dt = clip((n_set - n) / dt, -decel, +accel)`` with ``n_set = 0`` while disabled,
    faulted, or when no command arrived for ``comm_timeout_s``.
    """

    def __init__(self, accel_rpm_s: float, decel_rpm_s: float, comm_timeout_s: float, now_s: float):
        """Build the drive at rest.

        Args:
            accel_rpm_s: Ramp-up limit [rpm/s].
            decel_rpm_s: Ramp-down limit [rpm/s].
            comm_timeout_s: Without a command for this long the drive ramps down [s].
            now_s: Start time [s].
        """
        super().__init__(comm_timeout_s, now_s)
        self.accel, self.decel = accel_rpm_s, decel_rpm_s
        self.speed = 0.0

    def _integrate(self, dt: float, target: float) -> None:
        err = target - self.speed
        step = min(err, self.accel * dt) if err > 0 else max(err, -self.decel * dt)
        self.speed += step

    def at_setpoint(self) -> bool:
        """Return True when the speed is within 1 rpm of its target."""
        return abs(self.target() - self.speed) < 1.0


class ForceActuatorModel(_CommandedDevice):
    """A force-controlled, spring-loaded compliant axis in free air (the dry run's standoff).

    The actuator force follows the set-point with a first-order lag,
    ``F(t + dt) = F_set + (F(t) - F_set) exp(-dt / tau)``; with nothing to push against
    the piston runs to the end of its stroke at ``speed_m_s`` while a force is applied and
    back to the retracted end without one. A twin with contact replaces this later.
    """

    def __init__(self, tau_s: float, stroke_m: float, speed_m_s: float, comm_timeout_s: float, now_s: float):
        """Build the actuator retracted and unloaded.

        Args:
            tau_s: First-order lag of the force loop [s].
            stroke_m: Piston stroke [m].
            speed_m_s: Free-air piston speed [m/s].
            comm_timeout_s: Without a command for this long the force goes to zero [s].
            now_s: Start time [s].
        """
        super().__init__(comm_timeout_s, now_s)
        self.tau, self.stroke, self.speed = tau_s, stroke_m, speed_m_s
        self.force = 0.0
        self.position = 0.0

    def _integrate(self, dt: float, f_set: float) -> None:
        self.force = f_set + (self.force - f_set) * math.exp(-dt / self.tau)
        goal = self.stroke if f_set > 0.0 else 0.0
        move = self.speed * dt
        self.position += max(-move, min(move, goal - self.position))

    def at_setpoint(self) -> bool:
        """Return True when the force is within 0.5 N of its target."""
        return abs(self.target() - self.force) < 0.5

    def end_of_stroke(self) -> bool:
        """Return True at either end of the stroke."""
        return self.position <= 1e-6 or self.position >= self.stroke - 1e-6
