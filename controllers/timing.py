"""Time a zone path with ruckig: feed at exactly Ms along the lines, jerk-limited moves between.

The free ruckig has no offline intermediate waypoints, so the path is cut into sections that
each run state-to-state from rest to rest:
  * a *line section* (lead-in ramp, the raster line, lead-out ramp) is timed in one dimension,
    its Cartesian arc length s, with max velocity = the commanded feed Ms and the path's
    acceleration and jerk limits; the profile accelerates on the lead-in, cruises at exactly Ms
    over the whole line and stops on the lead-out. Joint angles follow s through a cubic spline
    of the IK solutions over s;
  * every other move (approach, transfer, retract) is a 6-DoF joint-space ruckig segment
    between consecutive waypoints under the arm's velocity, acceleration and jerk limits.
The result is sampled at the control period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory
from scipy.interpolate import CubicSpline

from controllers.raster import KIND_GRIND, KIND_LEAD_IN, KIND_LEAD_OUT, ZonePath
from models.errors import check_range


@dataclass(frozen=True)
class TimingConfig:
    """Motion limits for timing.

    Attributes:
        control_dt_s: Sample period of the output [s].
        path_accel_mm_s2: Acceleration limit along a line [mm/s^2].
        path_jerk_mm_s3: Jerk limit along a line [mm/s^3].
        joint_velocity_scale: Share of the arm's velocity limits used off the lines [-].
        joint_accel_rad_s2: Joint acceleration limit [rad/s^2].
        joint_jerk_rad_s3: Joint jerk limit [rad/s^3].
    """

    control_dt_s: float = 0.001
    path_accel_mm_s2: float = 100.0
    path_jerk_mm_s3: float = 1000.0
    joint_velocity_scale: float = 0.3
    joint_accel_rad_s2: float = 2.0
    joint_jerk_rad_s3: float = 20.0


@dataclass(frozen=True)
class TimedPath:
    """A joint reference trajectory sampled at the control period.

    Attributes:
        t_s: Sample times [s], (N,).
        q: Arm joint references [rad], (N, 6).
        dq: Joint velocity references [rad/s], (N, 6).
        on_line: Whether the sample lies on a line section (force control engaged), (N,).
        line: Raster line index per sample (-1 off the lines), (N,).
        feed_mm_s: Path speed on line sections [mm/s] (0 elsewhere), (N,).
        s_mm: Arc length along the current line section [mm] (0 elsewhere), (N,).
        force_scale: Share of the commanded force to apply (ramps on the leads), (N,).
    """

    t_s: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    on_line: np.ndarray
    line: np.ndarray
    feed_mm_s: np.ndarray
    s_mm: np.ndarray
    force_scale: np.ndarray


def _ruckig(start, end, vmax, amax, jmax, dt):
    """Rest-to-rest ruckig profile sampled at dt; returns positions, velocities (K, dofs)."""
    n = len(start)
    otg, inp, tr = Ruckig(n), InputParameter(n), Trajectory(n)
    inp.current_position, inp.target_position = list(start), list(end)
    inp.current_velocity = inp.current_acceleration = [0.0] * n
    inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(vmax), list(amax), list(jmax)
    if otg.calculate(inp, tr) not in (Result.Working, Result.Finished):
        raise ValueError("ruckig could not time a segment")
    k = max(1, int(np.ceil(tr.duration / dt)))
    ts = np.minimum(np.arange(1, k + 1) * dt, tr.duration)
    pv = [tr.at_time(t) for t in ts]
    return np.array([p[0] for p in pv]), np.array([p[1] for p in pv])


def time_path(
    path: ZonePath,
    q_path: np.ndarray,
    feed_mm_s: float,
    velocity_limit: np.ndarray,
    q_start: np.ndarray | None = None,
    cfg: TimingConfig | None = None,
    ramp_mm: float = 5.0,
) -> TimedPath:
    """Time a solved zone path.

    Args:
        path: The zone path.
        q_path: Joint solutions per waypoint [rad], (P, 6).
        feed_mm_s: Commanded feed speed Ms on the lines [mm/s].
        velocity_limit: Arm joint velocity limits [rad/s], (6,).
        q_start: Posture to start from (moved to the first waypoint first); None starts there.
        cfg: Timing limits.
        ramp_mm: Length of the force ramps at both ends of a line section [mm].

    Returns:
        The sampled trajectory.
    """
    cfg = cfg or TimingConfig()
    check_range("feed_mm_s", feed_mm_s, 0.1, 100.0, "mm/s")
    dt = cfg.control_dt_s
    vj = np.asarray(velocity_limit) * cfg.joint_velocity_scale
    aj, jj = np.full(6, cfg.joint_accel_rad_s2), np.full(6, cfg.joint_jerk_rad_s3)
    on = np.isin(path.kinds, (KIND_LEAD_IN, KIND_GRIND, KIND_LEAD_OUT))
    chunks = []  # (q, dq, on_line, line, feed, s, force_scale)

    def joint_move(qa, qb):
        if np.max(np.abs(qb - qa)) < 1e-9:
            return
        q, dq = _ruckig(qa, qb, vj, aj, jj, dt)
        z = np.zeros(len(q))
        chunks.append((q, dq, np.zeros(len(q), bool), np.full(len(q), -1), z, z, z))

    if q_start is not None:
        joint_move(np.asarray(q_start, dtype=float), q_path[0])
    i, n = 0, len(path.kinds)
    while i < n - 1:
        if on[i + 1]:
            j = i + 1
            while j + 1 < n and on[j + 1]:
                j += 1
            idx = np.arange(i, j + 1)  # lead start (previous point) .. lead-out end
            seg = np.linalg.norm(np.diff(path.points_mm[idx], axis=0), axis=1)
            s = np.concatenate([[0.0], np.cumsum(seg)])
            spline = CubicSpline(s, q_path[idx], axis=0)
            sp, sv = _ruckig([0.0], [s[-1]], [feed_mm_s], [cfg.path_accel_mm_s2], [cfg.path_jerk_mm_s3], dt)
            sp, sv = sp[:, 0], sv[:, 0]
            dq = spline(sp, 1) * sv[:, None]
            ramp = max(ramp_mm, 1e-9)
            scale = np.clip(sp / ramp, 0.0, 1.0) * np.clip((s[-1] - sp) / ramp, 0.0, 1.0)
            chunks.append((spline(sp), dq, np.ones(len(sp), bool), np.full(len(sp), path.line[j - 1]), sv, sp, scale))
            i = j
        else:
            joint_move(q_path[i], q_path[i + 1])
            i += 1
    q = np.concatenate([c[0] for c in chunks])
    return TimedPath(
        t_s=dt * np.arange(1, len(q) + 1),
        q=q,
        dq=np.concatenate([c[1] for c in chunks]),
        on_line=np.concatenate([c[2] for c in chunks]),
        line=np.concatenate([c[3] for c in chunks]),
        feed_mm_s=np.concatenate([c[4] for c in chunks]),
        s_mm=np.concatenate([c[5] for c in chunks]),
        force_scale=np.concatenate([c[6] for c in chunks]),
    )
