"""Closed force loop on the compliant axis: feedforward plus PI on the sensed force, anti-windup."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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
        self._axis = [float(x) for x in np.asarray(tool.axis_in_sensor)]
        g = self.gains
        # the settings each step reads, as floats, fetched once
        self._consts = (
            float(tool.actuator_range_n[0]),
            float(tool.actuator_range_n[1]),
            float(tool.stroke_range_m[1]) - g.stroke_margin_m,
            float(tool.stroke_range_m[0]) + g.stroke_margin_m,
            float(tool.spring_n_m),
            float(tool.spring_ref_m),
            GRAVITY_M_S2 * tool.moving_mass_kg,
            float(g.kp),
            float(g.ki),
        )
        self._sensed_weight_n = GRAVITY_M_S2 * tool.sensed_mass_kg
        self.command_n = 0.0
        self.measured_n = 0.0
        self.at_stop = ""
        self._integral = 0.0
        self.active = False
        self.scale = 1.0
        """Share of the command applied now, 0-1 (ramps on lead-in and lead-out); 0 retracts."""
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
    def setpoint_n(self) -> float:
        """Force the loop regulates to now: command x scale, 0 when released [N]."""
        return self.command_n * self.scale if self.active else 0.0

    def set_force(self, force_n: float) -> None:
        """Command a contact force [N], refused outside the safety limits."""
        self.command_n = self.limits.check_force(force_n)
        self.active = True

    def release(self) -> None:
        """Retract: command the actuator to pull the carriage back (always allowed)."""
        self.active = False
        self._integral = 0.0

    def measure(self, force_local: np.ndarray, tool_z_world: np.ndarray) -> float:
        """Gravity-compensated contact force along the actuator axis [N].

        Args:
            force_local: Sensor force, sensor frame [N], (3,).
            tool_z_world: Actuator axis in the world, (3,).
        """
        a = self._axis
        f = force_local[0] * a[0] + force_local[1] * a[1] + force_local[2] * a[2]
        return float(f - GRAVITY_M_S2 * self.tool.sensed_mass_kg * tool_z_world[2])

    def update(self, force_local, tool_z_world, stroke_m: float) -> float:
        """One control step.

        Args:
            force_local: Sensor force, sensor frame [N], (3,) (an array or 3 floats).
            tool_z_world: Actuator axis in the world, (3,).
            stroke_m: Measured carriage position [m].

        Returns:
            Actuator force command [N].
        """
        a = self._axis
        f = float(force_local[0] * a[0] + force_local[1] * a[1] + force_local[2] * a[2])
        z = float(tool_z_world[2])
        self.measured_n = measured = f - self._sensed_weight_n * z
        lo, hi, s_ext, s_ret, spring, spring_ref, weight, kp, ki = self._consts
        if not self.active or self.scale <= 0.0:
            self._integral = 0.0
            return lo
        stroke_m = float(stroke_m)
        self.at_stop = at_stop = "extended" if stroke_m >= s_ext else "retracted" if stroke_m <= s_ret else ""
        cmd = self.command_n * self.scale
        e = cmd - measured
        u = cmd + spring * (stroke_m - spring_ref) + weight * z + kp * e + ki * self._integral
        if not ((u >= hi and e > 0.0) or (u <= lo and e < 0.0) or at_stop):  # not saturated, off the stops
            self._integral += e * self.dt
        return min(hi, max(lo, u))
