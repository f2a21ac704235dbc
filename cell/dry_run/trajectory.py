"""Joint trajectories for dry runs: the standoff type, a synthetic raster, and loading a saved one."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cell.dry_run.controller_kinematics import make_kinematics
from cell.dry_run.kinematics import ToolKinematics, solve_ik
from models.errors import ConfigError, check_range


@dataclass(frozen=True)
class StandoffTrajectory:
    """Joint references and process set-points, one row per control cycle.

    Attributes:
        dt_s: Sample period [s] (the control period).
        q: Joint references (N, 6) [rad].
        normal: Surface normal under the tool (N, 3), unit, pointing away from the part.
        force_n: Force set-point (N,) [N] (0 = none).
        spindle_rpm: Spindle speed set-point (N,) [rpm].
        meta: What the trajectory is (source, zones and their set-points), JSON-able; copied
            into the dry-run report.
    """

    dt_s: float
    q: np.ndarray
    normal: np.ndarray
    force_n: np.ndarray
    spindle_rpm: np.ndarray
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        n = len(self.q)
        shapes = {"q": (n, 6), "normal": (n, 3), "force_n": (n,), "spindle_rpm": (n,)}
        for name, shape in shapes.items():
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ConfigError(f"trajectory.{name} must be finite of shape {shape}; got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "meta", dict(self.meta))
        if n < 2:
            raise ConfigError(f"trajectory needs at least 2 samples; got {n}")
        check_range("trajectory.dt_s", self.dt_s, 1e-5, 1.0, "s")

    def head(self, duration_s: float) -> StandoffTrajectory:
        """Return the first ``duration_s`` [s] of the trajectory (at least 2 samples)."""
        n = max(2, min(len(self), round(duration_s / self.dt_s)))
        meta = {**self.meta, "cut_to_s": n * self.dt_s} if n < len(self) else self.meta
        return StandoffTrajectory(self.dt_s, self.q[:n], self.normal[:n], self.force_n[:n], self.spindle_rpm[:n], meta)

    def __len__(self) -> int:
        return len(self.q)

    @property
    def duration_s(self) -> float:
        """Duration [s]."""
        return len(self.q) * self.dt_s


def raster_trajectory(
    q_start,
    dt_s: float = 0.002,
    width_m: float = 0.06,
    length_m: float = 0.10,
    spacing_m: float = 0.02,
    feed_m_s: float = 0.01,
    force_n: float = 40.0,
    spindle_rpm: float = 400.0,
    spin_up_s: float = 0.5,
    arm: ToolKinematics | None = None,
    duration_s: float | None = None,
) -> StandoffTrajectory:
    """Build a raster over a plane at the standoff pose given by ``q_start``.

    The dry run without ``--episode`` drives this synthetic raster (``--episode`` drives the
    planner's zone passes, see ``episode_trajectory``): boustrophedon lines over a plane
    below the tool, the tool axis held along the plane normal, solved to joint references
    with ``arm`` and sampled at the control period.

    The tool holds the orientation of ``q_start``; lines run along base x, stepping along
    base y; the first ``spin_up_s`` hold still while the spindle ramps up.

    Args:
        q_start: Joint angles (6,) [rad] of the first raster point (tool already at standoff).
        dt_s: Control period [s].
        width_m: Raster extent across the lines [m].
        length_m: Line length [m].
        spacing_m: Line spacing [m].
        feed_m_s: Feed speed along the path [m/s].
        force_n: Force set-point during the raster [N].
        spindle_rpm: Spindle speed set-point [rpm].
        spin_up_s: Initial hold while the spindle ramps [s].
        arm: Kinematic model; the controller's model when None.
        duration_s: If given, repeat the raster back and forth to last this long [s].

    Returns:
        The sampled trajectory.
    """
    arm = arm or make_kinematics()
    check_range("raster.feed_m_s", feed_m_s, 1e-4, 0.5, "m/s")
    check_range("raster.spacing_m", spacing_m, 1e-3, 1.0, "m")
    q0 = np.asarray(q_start, dtype=float)
    p0, r0 = arm.tool_pose(q0)
    n_lines = int(np.floor(width_m / spacing_m)) + 1
    corners = []
    for k in range(n_lines):
        xs = (0.0, length_m) if k % 2 == 0 else (length_m, 0.0)
        corners += [(xs[0], k * spacing_m), (xs[1], k * spacing_m)]
    corners = np.array(corners)
    seg = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    s_knots = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s_knots[-1])
    if duration_s is not None:
        moving = max(duration_s - spin_up_s, dt_s)
        s_samples = np.arange(0.0, moving, dt_s) * feed_m_s
        s_samples = total - np.abs(np.mod(s_samples, 2 * total) - total)  # back and forth
    else:
        s_samples = np.arange(0.0, total, dt_s * feed_m_s)
    # IK at 2 mm knots, linear joint interpolation in between (error << 0.1 mm).
    s_ik = np.linspace(0.0, total, max(2, int(np.ceil(total / 0.002)) + 1))
    xy_ik = np.column_stack([np.interp(s_ik, s_knots, corners[:, i]) for i in range(2)])
    q_ik, q = [], q0
    for xy in xy_ik:
        q = solve_ik(arm, p0 + np.array([xy[0], xy[1], 0.0]), r0, q)
        q_ik.append(q)
    q_ik = np.array(q_ik)
    q_run = np.column_stack([np.interp(s_samples, s_ik, q_ik[:, j]) for j in range(6)])
    n_hold = round(spin_up_s / dt_s)
    q_all = np.vstack([np.repeat(q_ik[:1], n_hold, axis=0), q_run])
    n = len(q_all)
    normal = np.repeat(-r0[:, 2][None, :], n, axis=0)  # tool axis points into the part
    force = np.where(np.arange(n) < n_hold, 0.0, force_n)
    return StandoffTrajectory(dt_s, q_all, normal, force, np.full(n, float(spindle_rpm)))


def load_trajectory(path: str | Path) -> StandoffTrajectory:
    """Load a trajectory from ``.npz`` with arrays ``q`` (N, 6) [rad] and ``dt_s``.

    Optional arrays: ``normal`` (N, 3) (default +z), ``force_n`` (N,) [N] (default 0),
    ``spindle_rpm`` (N,) [rpm] (default 0).
    """
    where = f"trajectory {str(path)!r}"
    try:
        if not zipfile.is_zipfile(path):
            raise ConfigError(f"{where} is not an .npz file (arrays q and dt_s, as numpy.savez writes them)")
        with np.load(Path(path), allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except ConfigError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ConfigError(f"cannot read {where} as .npz: {exc}") from None
    for key in ("q", "dt_s"):
        if key not in data:
            raise ConfigError(f"{where} lacks array {key!r}; has {sorted(data)}")
    try:
        q, dt = np.asarray(data["q"], dtype=float), np.asarray(data["dt_s"], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: q and dt_s must be numbers: {exc}") from None
    if dt.size != 1 or q.ndim != 2:
        raise ConfigError(f"{where}: q must be (N, 6) and dt_s one number; got {q.shape} and {dt.shape}")
    n = len(q)
    try:
        return StandoffTrajectory(
            float(dt.reshape(())),
            q,
            data.get("normal", np.tile([0.0, 0.0, 1.0], (n, 1))),
            data.get("force_n", np.zeros(n)),
            data.get("spindle_rpm", np.zeros(n)),
        )
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:  # normal, force_n or spindle_rpm not numbers
        raise ConfigError(f"{where}: normal, force_n and spindle_rpm must be numbers: {exc}") from None


def approach(q_from, q_to, dt_s: float, qd_max_rad_s) -> np.ndarray:
    """Joint-space move from ``q_from`` to ``q_to`` [rad] at half the speed limit [rad/s].

    Returns:
        References (M, 6) [rad] sampled at ``dt_s`` [s], ending at ``q_to``.
    """
    q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
    t_needed = float(np.max(np.abs(q_to - q_from) / (0.5 * np.asarray(qd_max_rad_s, float))))
    m = max(1, int(np.ceil(t_needed / dt_s)))
    s = (1 - np.cos(np.pi * np.arange(1, m + 1) / m)) / 2  # smooth start and stop
    return q_from + s[:, None] * (q_to - q_from)
