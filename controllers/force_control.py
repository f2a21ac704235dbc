"""Closed force loop on the compliant axis: feedforward plus PI on the sensed force, anti-windup."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from controllers.joint_control import InterfaceView
from controllers.robot_model import ToolParams
from controllers.safety import SetpointLimits

GRAVITY_M_S2 = 9.81
"""Standard gravity [m/s^2] (world -z)."""
SENSOR_FORCE = ("ft_sensor/force.x", "ft_sensor/force.y", "ft_sensor/force.z")
"""State interfaces of the force sensor, sensor frame [N]."""
TOOL_Z = ("tcp/rotation.xz", "tcp/rotation.yz", "tcp/rotation.zz")
"""State interfaces of the actuator axis in the world: the tool frame's z column."""
STROKE = "actuator/position"
"""State interface of the stroke sensor [m]."""
EFFORT = "actuator/effort"
"""Command interface of the actuator's valve force [N]."""


@dataclass(frozen=True)
class ForceGains:
    """Force-loop settings.

    Attributes:
        kp: Proportional gain on the force error [N/N].
        ki: Integral gain [1/s].
        stroke_margin_m: Distance from an end stop inside which the carriage counts as on it
            and the integrator is frozen [m].
    """

    kp: float = 0.8
    ki: float = 40.0
    stroke_margin_m: float = 0.0005


COMMAND, SCALE, ACTIVE, INTEGRAL, MEASURED, AT_STOP = range(6)
"""Positions in ``ForceController.state``: command [N], its share 0-1, active (1/0), the
integral of the error [N s], the last measured force [N], the end stop (1 extended, -1
retracted, 0 off the stops)."""
_STOPS = {1.0: "extended", -1.0: "retracted", 0.0: ""}


@njit(cache=True)
def force_update(f0: float, f1: float, f2: float, z: float, stroke_m: float, state, consts) -> float:
    """One step of the force loop (see ``ForceController``); advances ``state``.

    Args:
        f0, f1, f2: Sensor force, sensor frame [N].
        z: Vertical component of the actuator axis in the world.
        stroke_m: Measured carriage position [m].
        state: The loop's state, (6,), at the positions COMMAND ... AT_STOP.
        consts: Actuator axis in the sensor frame (3), sensed weight [N], actuator range
            low and high [N], extended and retracted stop thresholds [m], spring [N/m],
            spring reference [m], moving weight [N], kp, ki [1/s], control period [s].

    Returns:
        Actuator force command [N].
    """
    f = f0 * consts[0] + f1 * consts[1] + f2 * consts[2]
    measured = f - consts[3] * z
    state[MEASURED] = measured
    lo, hi = consts[4], consts[5]
    if state[ACTIVE] == 0.0 or state[SCALE] <= 0.0:
        state[INTEGRAL] = 0.0
        return lo
    at_stop = 1.0 if stroke_m >= consts[6] else -1.0 if stroke_m <= consts[7] else 0.0
    state[AT_STOP] = at_stop
    cmd = state[COMMAND] * state[SCALE]
    e = cmd - measured
    u = cmd + consts[8] * (stroke_m - consts[9]) + consts[10] * z + consts[11] * e + consts[12] * state[INTEGRAL]
    if not ((u >= hi and e > 0.0) or (u <= lo and e < 0.0) or at_stop != 0.0):  # not saturated, off the stops
        state[INTEGRAL] += e * consts[13]
    return min(hi, max(lo, u))


class ForceController:
    """Holds the commanded normal force from the force sensor reading.

    Measured contact force along the actuator axis z (pointing at the surface), from the
    sensor force f (carriage on spindle, sensor frame) with the sensed mass m_s compensated:
        F = f . a_s + m_s g_w . z_w,   g_w = (0, 0, -9.81)
    Actuator command, from the carriage's balance u - k (s - s0) + M g_w . z_w - F = 0:
        u = F_cmd + k (s - s0) - M g_w . z_w + kp e + ki int(e),   e = F_cmd - F
    ``scale`` (0-1) ramps the setpoint on a path's lead-in and lead-out: the command itself
    passed the safety check once, the ramp towards it is not a new command; 0 retracts.
    The integrator is frozen while the output saturates in the error's direction (clamping
    anti-windup) and while the carriage sits within ``stroke_margin_m`` of an end stop: at
    the extended stop there is no contact to regulate (approach), at the retracted stop the
    robot, not the actuator, sets the force (``at_stop`` tells which).

    The law is ``force_update``, a compiled function of the state array ``state`` and the
    constants ``consts``: the simulated cell's compiled control cycle (``cell.fast_cycle``)
    runs the same function on the same arrays.
    """

    def __init__(
        self, dt: float, tool: ToolParams, gains: ForceGains | None = None, limits: SetpointLimits | None = None
    ):
        """Build the loop.

        Args:
            dt: Control period [s].
            tool: Actuator parameters from the controller's robot model.
            gains: Loop settings; defaults to ForceGains().
            limits: Safety limits the force command is checked against.
        """
        self.dt = float(dt)
        self.tool = tool
        self.gains = gains or ForceGains()
        self.limits = limits or SetpointLimits()
        g = self.gains
        axis = np.asarray(tool.axis_in_sensor, dtype=float)
        self.consts = np.array(
            [
                *axis,
                GRAVITY_M_S2 * tool.sensed_mass_kg,
                tool.actuator_range_n[0],
                tool.actuator_range_n[1],
                float(tool.stroke_range_m[1]) - g.stroke_margin_m,
                float(tool.stroke_range_m[0]) + g.stroke_margin_m,
                tool.spring_n_m,
                tool.spring_ref_m,
                GRAVITY_M_S2 * tool.moving_mass_kg,
                g.kp,
                g.ki,
                self.dt,
            ],
            dtype=float,
        )
        """What ``force_update`` reads (see there), fetched once."""
        self.state = np.zeros(6)
        """The loop's state (positions COMMAND ... AT_STOP)."""
        self.state[SCALE] = 1.0
        self._views: tuple[np.ndarray, ...] = ()

    def state_interfaces(self) -> tuple[str, ...]:
        """Names of the state interfaces ``control`` reads: sensor force, tool axis, stroke."""
        return (*SENSOR_FORCE, *TOOL_Z, STROKE)

    def command_interfaces(self) -> tuple[str, ...]:
        """Names of the command interfaces ``control`` writes: the valve force."""
        return (EFFORT,)

    def assign(self, state: InterfaceView, command: InterfaceView) -> None:
        """Claim the interfaces of the hardware boundary, once.

        Args:
            state: Claims state interfaces as a view, ``state(*names)``.
            command: Claims command interfaces as a view, ``command(*names)``.
        """
        self._views = (state(*SENSOR_FORCE), state(*TOOL_Z), state(STROKE), command(EFFORT))

    def control(self) -> None:
        """One control step on the assigned interfaces (see ``update``)."""
        f, z, stroke, u = self._views
        u[0] = self.update(f.tolist(), z.tolist(), stroke.item())

    @property
    def command_n(self) -> float:
        """Commanded contact force [N]."""
        return float(self.state[COMMAND])

    @property
    def scale(self) -> float:
        """Share of the command applied now, 0-1 (ramps on lead-in and lead-out); 0 retracts."""
        return float(self.state[SCALE])

    @scale.setter
    def scale(self, value: float) -> None:
        self.state[SCALE] = value

    @property
    def active(self) -> bool:
        """Whether a force is commanded (False: released, the carriage retracts)."""
        return bool(self.state[ACTIVE])

    @property
    def measured_n(self) -> float:
        """Gravity-compensated contact force of the last step [N]."""
        return float(self.state[MEASURED])

    @property
    def at_stop(self) -> str:
        """End stop the carriage sat at in the last active step: "extended", "retracted" or ""."""
        return _STOPS[float(self.state[AT_STOP])]

    @property
    def setpoint_n(self) -> float:
        """Force the loop regulates to now: command x scale, 0 when released [N]."""
        return self.command_n * self.scale if self.active else 0.0

    def set_force(self, force_n: float) -> None:
        """Command a contact force [N], refused outside the safety limits."""
        self.state[COMMAND] = self.limits.check_force(force_n)
        self.state[ACTIVE] = 1.0

    def release(self) -> None:
        """Retract: command the actuator to pull the carriage back (always allowed)."""
        self.state[ACTIVE] = 0.0
        self.state[INTEGRAL] = 0.0

    def measure(self, force_local: np.ndarray, tool_z_world: np.ndarray) -> float:
        """Gravity-compensated contact force along the actuator axis [N].

        Args:
            force_local: Sensor force, sensor frame [N], (3,).
            tool_z_world: Actuator axis in the world, (3,).
        """
        a = self.consts
        f = force_local[0] * a[0] + force_local[1] * a[1] + force_local[2] * a[2]
        return float(f - a[3] * tool_z_world[2])

    def update(self, force_local, tool_z_world, stroke_m: float) -> float:
        """One control step.

        Args:
            force_local: Sensor force, sensor frame [N], (3,) (an array or 3 floats).
            tool_z_world: Actuator axis in the world, (3,).
            stroke_m: Measured carriage position [m].

        Returns:
            Actuator force command [N].
        """
        f0, f1, f2 = (float(x) for x in force_local)
        return force_update(f0, f1, f2, float(tool_z_world[2]), float(stroke_m), self.state, self.consts)
