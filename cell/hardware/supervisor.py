"""Safety supervisor: checks every command against the cell's limits, clamps or rejects it."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from cell.hardware.limits import HardwareLimits
from cell.hardware.specs import joint_names


class SupervisorEvent(NamedTuple):
    """One clamp or rejection.

    Attributes:
        cycle: Control cycle index.
        t_s: Cycle time [s] (monotonic).
        interface: Command interface concerned (``arm/joints`` for a whole reference).
        action: ``clamp`` or ``reject``.
        requested: Requested value (max over joints for joint checks).
        sent: Value sent instead.
        reason: Which limit, in words.
    """

    cycle: int
    t_s: float
    interface: str
    action: str
    requested: float
    sent: float
    reason: str


class SafetySupervisor:
    """Filters commands; ``check`` returns the command that may go on the wire.

    Rules (limits from ``cell.hardware.limits``: the cell's, narrowed by ``assets/hil/limits.toml``):

    - Force set-point: 0 while the actuator is disabled; while enabled 0 (no force) or within
      [force.min_n, force.max_n]. Above the maximum it is clamped to it; a NaN, negative
      value or one between 0 and the minimum is rejected and 0 is sent (never raise force to
      satisfy a limit).
    - Spindle speed: 0 while disabled; within [0, spindle.max_rpm] while enabled; above is
      clamped, NaN or negative is rejected (0 sent).
    - Joint references, only while the arm is enabled (a disabled arm is sent its measured
      position): a non-finite reference is rejected (previous reference held); positions are
      clamped to the joint limits; the step from the previous reference is clamped to
      ``qd_max * dt`` (joint speed); the feed-forward is clamped to ``qd_max``; a reference
      whose tool-centre point leaves the workspace box or the reach shell about the shoulder
      is rejected (previous reference held).

    Every intervention is a ``SupervisorEvent``. The output always lies inside the limits;
    ``HardwareInterface.write`` sends nothing else.
    """

    def __init__(
        self,
        limits: HardwareLimits,
        tool_position: Callable[[np.ndarray], np.ndarray],
        period_s: float,
    ):
        """Build the supervisor.

        Args:
            limits: The safety limits.
            tool_position: Forward kinematics, joint angles (6,) [rad] -> tool position (3,) [m].
            period_s: Control period [s] (joint speed limit per cycle).
        """
        self.limits, self.tool_position, self.period_s = limits, tool_position, period_s
        joints, box = limits.joints, limits.workspace
        self.q_min = np.asarray(joints.position_min_rad, dtype=float)
        self.q_max = np.asarray(joints.position_max_rad, dtype=float)
        self.qd_max = np.asarray(joints.velocity_max_rad_s, dtype=float)
        self.box_min = np.asarray(box.min_m, dtype=float)
        self.box_max = np.asarray(box.max_m, dtype=float)
        self.shoulder = np.asarray(box.shoulder_m, dtype=float)
        self.reach = (float(box.reach_m[0]), float(box.reach_m[1]))
        self.events: list[SupervisorEvent] = []
        self._q_names = [f"arm/{j}/position" for j in joint_names()]
        self._qd_names = [f"arm/{j}/velocity" for j in joint_names()]
        self._q_prev: list[float] | None = None
        self._arm_was_enabled = False
        # the same limits as plain floats, for the per-cycle checks
        self._q_lo, self._q_hi = self.q_min.tolist(), self.q_max.tolist()
        self._qd_lim = self.qd_max.tolist()
        self._step_max = (self.qd_max * period_s).tolist()
        self._box_min, self._box_max = self.box_min.tolist(), self.box_max.tolist()
        self._shoulder = self.shoulder.tolist()

    def _event(self, cycle, t_s, interface, action, requested, sent, reason) -> None:
        self.events.append(SupervisorEvent(cycle, t_s, interface, action, float(requested), float(sent), reason))

    def _process(self, out, name, enabled, low, high, cycle, t_s) -> None:
        v = out[name]
        if not enabled:
            if v != 0.0:
                self._event(cycle, t_s, name, "clamp", v, 0.0, "must be 0 while disabled")
            out[name] = 0.0
        elif not math.isfinite(v) or v < 0.0:
            self._event(cycle, t_s, name, "reject", v, 0.0, "not a finite non-negative value")
            out[name] = 0.0
        elif 0.0 < v < low:
            self._event(cycle, t_s, name, "reject", v, 0.0, f"below minimum {low:g}")
            out[name] = 0.0
        elif v > high:
            self._event(cycle, t_s, name, "clamp", v, high, f"above maximum {high:g}")
            out[name] = high

    def check(
        self, command: Mapping[str, float], state: Mapping[str, float], cycle: int, t_s: float
    ) -> dict[str, float]:
        """Return ``command`` with every value inside the limits, recording each change.

        Per-cycle work is plain float arithmetic on the 6 joints (no small numpy arrays, which
        cost more in call overhead than they save at this size), plus one forward kinematics.

        Args:
            command: Full command map by interface name.
            state: Latest state map (the measured q is sent while the arm is disabled).
            cycle: Control cycle index.
            t_s: Cycle time [s].

        Returns:
            A new command map that is safe to send.
        """
        lim = self.limits
        out = dict(command)
        isfinite = math.isfinite
        for flag in ("arm/enable", "spindle/enable", "actuator/enable"):
            v = out.get(flag, 0.0)
            out[flag] = 1.0 if (isfinite(v) and v >= 0.5) else 0.0
        self._process(out, "actuator/force", out["actuator/enable"] > 0, lim.force.min_n, lim.force.max_n, cycle, t_s)
        self._process(out, "spindle/speed", out["spindle/enable"] > 0, 0.0, lim.spindle.max_rpm, cycle, t_s)
        get = state.get
        measured = [float(get(n, 0.0)) for n in self._q_names]
        if self._q_prev is None or not self._arm_was_enabled:
            self._q_prev = measured  # speed limit relative to where a re-enabled arm stands
        enabled = out["arm/enable"] > 0.0
        self._arm_was_enabled = enabled
        if not enabled:
            q, qd = measured, [0.0] * 6
        else:
            q = [float(out[n]) for n in self._q_names]
            qd = [float(out[n]) for n in self._qd_names]
            q, qd = self._check_joints(q, qd, cycle, t_s)
        self._q_prev = q
        for name, v in zip(self._q_names, q):
            out[name] = v
        for name, v in zip(self._qd_names, qd):
            out[name] = v
        return out

    def _check_joints(self, q: list[float], qd: list[float], cycle, t_s) -> tuple[list[float], list[float]]:
        prev = self._q_prev
        isfinite = math.isfinite
        if not (all(map(isfinite, q)) and all(map(isfinite, qd))):
            self._event(cycle, t_s, "arm/joints", "reject", float("nan"), 0.0, "not finite")
            return list(prev), [0.0] * 6
        lo, hi = self._q_lo, self._q_hi
        over = [i for i in range(6) if q[i] < lo[i] or q[i] > hi[i]]
        if over:
            i = over[0]
            req = q[i]
            q = [min(max(v, a), b) for v, a, b in zip(q, lo, hi)]
            self._event(cycle, t_s, self._q_names[i], "clamp", req, q[i], "joint limit")
        step_max = self._step_max
        step = [a - b for a, b in zip(q, prev)]
        ratio = [abs(d) / m for d, m in zip(step, step_max)]
        worst = max(ratio)
        if worst > 1 + 1e-9:
            i = ratio.index(worst)
            q = [b + min(max(d, -m), m) for b, d, m in zip(prev, step, step_max)]
            self._event(
                cycle,
                t_s,
                self._qd_names[i],
                "clamp",
                step[i] / self.period_s,
                (q[i] - prev[i]) / self.period_s,
                "joint speed limit",
            )
        qd_max = self._qd_lim
        ratio = [abs(v) / m for v, m in zip(qd, qd_max)]
        worst = max(ratio)
        if worst > 1.0:
            i = ratio.index(worst)
            req = qd[i]
            qd = [min(max(v, -m), m) for v, m in zip(qd, qd_max)]
            self._event(cycle, t_s, self._qd_names[i], "clamp", req, qd[i], "feed-forward limit")
        x, y, z = (float(c) for c in self.tool_position(np.array(q)))
        bmin, bmax = self._box_min, self._box_max
        if not (bmin[0] <= x <= bmax[0] and bmin[1] <= y <= bmax[1] and bmin[2] <= z <= bmax[2]):
            p = (x, y, z)
            excess = [max(a - v, v - b) for v, a, b in zip(p, bmin, bmax)]
            axis = excess.index(max(excess))
            self._event(
                cycle,
                t_s,
                "arm/joints",
                "reject",
                p[axis],
                float("nan"),
                f"tool leaves the workspace box on axis {'xyz'[axis]}",
            )
            return list(prev), [0.0] * 6
        sx, sy, sz = self._shoulder
        reach = math.sqrt((x - sx) ** 2 + (y - sy) ** 2 + (z - sz) ** 2)
        if not self.reach[0] <= reach <= self.reach[1]:
            lo_r, hi_r = self.reach
            self._event(
                cycle, t_s, "arm/joints", "reject", reach, float("nan"), f"tool outside the reach {lo_r:g}-{hi_r:g} m"
            )
            return list(prev), [0.0] * 6
        return q, qd
