"""Time a zone path with ruckig: feed at exactly Ms along the lines, jerk-limited moves between.

The free ruckig has no offline intermediate waypoints, so the path is cut into sections that
each run state-to-state from rest to rest:
  * a *line section* (lead-in ramp, the raster line, lead-out ramp) is timed in one dimension,
    its Cartesian arc length s, under the path's acceleration and jerk limits. With one feed Ms
    the profile accelerates on the lead-in, cruises at exactly Ms over the whole line and stops
    on the lead-out. With a feed per chord (position-resolved feed, models.dwell) the section is
    a chain of ruckig segments, one per run of chords at the same feed v_k: segment k runs with
    max velocity v_k from the slower of its own and the previous feed to the slower of its own
    and the next, so the speed never exceeds a chord's feed, every change stays within the
    acceleration and jerk limits (accelerations are continuous: every knot has a = 0), and the
    dwell a chord actually gets is read back from the sampled profile (``line_slices``).
    Joint angles follow s through a cubic spline of the IK solutions over s;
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
from models.errors import ConfigError, check_range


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


def _trajectory(start, end, vmax, amax, jmax, v_start=None, v_end=None) -> Trajectory:
    """Time-optimal ruckig profile between two states with zero acceleration at both ends."""
    n = len(start)
    otg, inp, tr = Ruckig(n), InputParameter(n), Trajectory(n)
    inp.current_position, inp.target_position = list(start), list(end)
    inp.current_velocity = [0.0] * n if v_start is None else list(v_start)
    inp.target_velocity = [0.0] * n if v_end is None else list(v_end)
    inp.current_acceleration = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(vmax), list(amax), list(jmax)
    if otg.calculate(inp, tr) not in (Result.Working, Result.Finished):
        raise ValueError("ruckig could not time a segment")
    return tr


def _sample(trajectories: list[Trajectory], dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (K, dofs) of consecutive trajectories sampled every dt from their start."""
    ends = np.cumsum([tr.duration for tr in trajectories])
    k = max(1, int(np.ceil(ends[-1] / dt - 1e-9)))
    ts = np.minimum(np.arange(1, k + 1) * dt, ends[-1])
    seg = np.minimum(np.searchsorted(ends, ts - 1e-12), len(trajectories) - 1)
    local = ts - np.concatenate([[0.0], ends[:-1]])[seg]
    pv = [trajectories[i].at_time(min(t, trajectories[i].duration)) for i, t in zip(seg, local)]
    return np.array([p[0] for p in pv]), np.array([p[1] for p in pv])


def _sample_1d(trajectories: list[Trajectory], dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``_sample`` for one-dof trajectories, evaluated from ruckig's jerk phases in arrays.

    Each profile is seven phases of constant jerk with their start state (p, v, a); between
    them p(t) = p0 + v0 t + a0 t^2 / 2 + j t^3 / 6 exactly, so sampling needs no Python call per
    sample (a pass has some 10^5 of them). A profile may begin with up to two brake phases (a
    start speed above a segment's feed on a segment too short to shed it within the limits,
    as position-resolved feed gives); they are constant-jerk phases alike and come first.
    """
    starts, p0, v0, a0, jerk, t0 = [], [], [], [], [], 0.0
    for tr in trajectories:
        prof = tr.profiles[0][0]
        brake = prof.brake
        if brake.duration > 0.0:
            bt = [t for t in brake.t if t > 0.0]
            starts.append(t0 + np.concatenate([[0.0], np.cumsum(bt)[:-1]]))
            nb = len(bt)
            p0.append(brake.p[:nb]), v0.append(brake.v[:nb]), a0.append(brake.a[:nb]), jerk.append(brake.j[:nb])
        tb = t0 + brake.duration
        starts.append(tb + np.concatenate([[0.0], np.cumsum(prof.t)[:-1]]))
        p0.append(prof.p[:7]), v0.append(prof.v[:7]), a0.append(prof.a[:7]), jerk.append(prof.j)
        t0 += tr.duration
    starts, p0, v0, a0, jerk = (np.concatenate(x) for x in (starts, p0, v0, a0, jerk))
    k = max(1, int(np.ceil(t0 / dt - 1e-9)))
    ts = np.minimum(np.arange(1, k + 1) * dt, t0)
    ph = np.searchsorted(starts, ts, side="right") - 1
    tau = ts - starts[ph]
    pos = p0[ph] + tau * (v0[ph] + tau * (0.5 * a0[ph] + tau * jerk[ph] / 6.0))
    vel = v0[ph] + tau * (a0[ph] + 0.5 * tau * jerk[ph])
    return pos[:, None], vel[:, None]


def _ruckig(start, end, vmax, amax, jmax, dt):
    """Rest-to-rest ruckig profile sampled at dt; returns positions, velocities (K, dofs)."""
    return _sample([_trajectory(start, end, vmax, amax, jmax)], dt)


def _feed_profile(s_knots: np.ndarray, feeds: np.ndarray, amax: float, jmax: float, dt: float):
    """Arc length and speed along a line section whose segment k runs at feed ``feeds[k]`` at most.

    Consecutive segments at the same feed are merged; the section starts and ends at rest.

    Returns:
        (s, v) sampled every dt [mm], [mm/s].
    """
    change = np.flatnonzero(np.abs(np.diff(feeds)) > 1e-9) + 1
    bounds = np.concatenate([[0], change, [len(feeds)]])
    knots = s_knots[bounds]
    v = feeds[bounds[:-1]]
    edge = np.concatenate([[0.0], np.minimum(v[:-1], v[1:]), [0.0]])
    trs = [
        _trajectory([knots[k]], [knots[k + 1]], [v[k]], [amax], [jmax], [edge[k]], [edge[k + 1]]) for k in range(len(v))
    ]
    sp, sv = _sample_1d(trs, dt)
    return sp[:, 0], sv[:, 0]


def line_slices(tp: TimedPath) -> dict[int, tuple[int, int]]:
    """Sample ranges [start, stop) of every line section of a timed path, by raster line.

    A raster line is one contiguous section of on-line samples; with the section's arc lengths
    (``tp.s_mm``) they tell which chord each sample lies on, and so the time each chord actually
    got (the dwell of position-resolved feed, read back from the motion profile).

    Args:
        tp: The timed path.

    Returns:
        Line index -> (start, stop) sample indices.
    """
    label = np.where(tp.on_line, tp.line, -2)
    cut = np.flatnonzero(np.diff(label)) + 1
    starts, stops = np.concatenate([[0], cut]), np.concatenate([cut, [len(label)]])
    return {int(label[a]): (int(a), int(b)) for a, b in zip(starts, stops) if label[a] >= 0}


def time_path(
    path: ZonePath,
    q_path: np.ndarray,
    feed_mm_s: float,
    velocity_limit: np.ndarray,
    q_start: np.ndarray | None = None,
    cfg: TimingConfig | None = None,
    ramp_mm: float = 5.0,
    point_feed_mm_s: np.ndarray | None = None,
) -> TimedPath:
    """Time a solved zone path.

    Args:
        path: The zone path.
        q_path: Joint solutions per waypoint [rad], (P, 6).
        feed_mm_s: Commanded feed speed Ms on the lines [mm/s] (the mean feed when
            ``point_feed_mm_s`` is given; checked against the same range).
        velocity_limit: Arm joint velocity limits [rad/s], (6,).
        q_start: Posture to start from (moved to the first waypoint first); None starts there.
        cfg: Timing limits.
        ramp_mm: Length of the force ramps at both ends of a line section [mm].
        point_feed_mm_s: Feed of the motion that ends at each waypoint [mm/s], (P,), used on the
            line sections (position-resolved feed); a lead runs at its line's first or last
            chord's feed. None runs every line at ``feed_mm_s``.

    Returns:
        The sampled trajectory.
    """
    cfg = cfg or TimingConfig()
    check_range("feed_mm_s", feed_mm_s, 0.1, 100.0, "mm/s")
    if point_feed_mm_s is not None:
        pf = np.asarray(point_feed_mm_s, dtype=float)
        if pf.shape != (len(path.kinds),) or not np.all((pf >= 0.1) & (pf <= 100.0)):
            raise ConfigError(f"point_feed_mm_s must be (P,) = ({len(path.kinds)},) feeds in [0.1, 100] mm/s")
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
            if point_feed_mm_s is None:
                tr = _trajectory([0.0], [s[-1]], [feed_mm_s], [cfg.path_accel_mm_s2], [cfg.path_jerk_mm_s3])
                sp, sv = (x[:, 0] for x in _sample_1d([tr], dt))
            else:
                feeds = np.asarray(point_feed_mm_s, dtype=float)[idx[1:]].copy()
                feeds[0], feeds[-1] = feeds[min(1, len(feeds) - 1)], feeds[max(len(feeds) - 2, 0)]
                sp, sv = _feed_profile(s, feeds, cfg.path_accel_mm_s2, cfg.path_jerk_mm_s3, dt)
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
