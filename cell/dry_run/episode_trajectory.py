"""Dry-run trajectories from the episode planner: the zone passes at a standoff, at the control rate."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from cell import names
from cell.decision_bridge import DecisionBridge
from cell.dry_run.controller_kinematics import ControllerKinematics
from cell.dry_run.trajectory import StandoffTrajectory
from cell.episode import Episode
from cell.episode_config import EpisodeConfig, load_episode_config
from cell.episode_plan import cell_path_ik
from cell.hardware.limits import CELL, HardwareLimits
from controllers.ik import IKConfig
from controllers.raster import ZonePath
from controllers.timing import TimingConfig, time_path
from models.errors import check_range
from models.sandpaper import SandpaperState
from policy.zone_dynamics import action_to_process

STANDOFF_MM = 20.0
"""Default standoff of the tool from the surface along the normal [mm]."""
STANDOFF_CLEARANCE_MM = 2.0
"""Smallest gap left with the actuator's carriage at its extended end stop [mm]."""
SPIN_UP_S = 0.5
"""Hold at the first reference while the spindle ramps up [s]."""


@dataclass(frozen=True)
class ZoneSetpoints:
    """The process parameters of one zone's dry-run pass, and what the pass would remove.

    Attributes:
        zone: Zone label.
        region: Its region's name.
        force_n: Force set-point F [N].
        spindle_rpm: Spindle speed Rs [rpm].
        feed_mm_s: Feed speed Ms [mm/s].
        source: ``decision`` (the decision maker's first action) or ``flag`` (given values).
        measured_mm: Gauged mean thickness of the zone before the pass [mm].
        target_mm: The region's target [mm].
        predicted_removal_mm: Zone-average depth the pass would remove [mm], from the shared
            per-pass removal function (``models.zone_pass``) with the catalogue coefficient
            and a fresh paper: what the cell knows before grinding (the task's hidden factor
            and the pass-to-pass variation are not known to it).
    """

    zone: int
    region: str
    force_n: float
    spindle_rpm: float
    feed_mm_s: float
    source: str
    measured_mm: float
    target_mm: float
    predicted_removal_mm: float


def standoff_path(path: ZonePath, standoff_mm: float) -> ZonePath:
    """Return a copy of ``path`` with every point moved ``standoff_mm`` [mm] along its normal."""
    return replace(path, points_mm=path.points_mm + float(standoff_mm) * path.normals)


def min_standoff_mm(episode) -> float:
    """Smallest standoff [mm]: the carriage's travel beyond the planned stroke, plus a clearance.

    Without contact a commanded force drives the carriage to its extended end stop, which
    puts the disc ``stroke_max - IKConfig.stroke_m`` closer to the surface than planned.
    """
    model = episode.scene.model
    stroke_max = float(model.jnt_range[model.joint(names.STROKE_JOINT).id][1])
    return 1e3 * (stroke_max - IKConfig().stroke_m) + STANDOFF_CLEARANCE_MM


def decision_setpoints(episode, zones: int, force_n=None, spindle_rpm=None, feed_mm_s=None) -> list[ZoneSetpoints]:
    """The decision maker's first action on each of the first ``zones`` zones.

    As ``cell.episode.Episode.run`` does before a zone's first pass: the zone is gauged, the
    decision maker (bound per region) reads (H, Ha, Ma) with a fresh paper and answers
    (F, Rs, Ms). Nothing is ground in a dry run, so each zone is seen as before its first
    pass. Values given as arguments replace the decision maker's (``source = flag`` when all
    three are given; the decision maker is then not loaded).

    Args:
        episode: A ``cell.episode.Episode`` (planned, not run).
        zones: How many zones, from the first.
        force_n: Fixed force F for every zone [N], or None.
        spindle_rpm: Fixed spindle speed Rs [rpm], or None.
        feed_mm_s: Fixed feed Ms [mm/s], or None.
    """
    fixed = (force_n, spindle_rpm, feed_mm_s)
    flags = all(v is not None for v in fixed)
    plan, cfg = episode.plan, episode.cfg
    bridge = DecisionBridge(cfg.decision, plan.zone_model, cfg.gauge_sigma_mm, catalogue=cfg.loaded_catalogue())
    out = []
    for z in plan.zones[:zones]:
        r = z.region
        paper = SandpaperState(r.grit)
        readings = episode.read_gauge(z)
        meas = float(readings.mean())
        act = [float(v or 0.0) for v in fixed]
        if not flags:
            obs = bridge.observation(r, readings, bridge.nominal_rate(r, paper), paper.usage_s)
            act = [float(x) for x in action_to_process(bridge.maker(r).act(obs))[0]]
            act = [a if v is None else float(v) for a, v in zip(act, fixed)]
        depth = bridge.expected_depth(r, paper, act)
        source = "flag" if flags else "decision"
        out.append(ZoneSetpoints(z.label, r.name, *act, source, meas, r.target_mm, depth))
    return out


def episode_trajectory(
    config: EpisodeConfig | str | Path | None = None,
    zones: int = 1,
    standoff_mm: float = STANDOFF_MM,
    period_s: float = 0.002,
    force_n: float | None = None,
    spindle_rpm: float | None = None,
    feed_mm_s: float | None = None,
    limits: HardwareLimits | None = None,
) -> StandoffTrajectory:
    """Plan an episode and return its first zones' passes as a standoff trajectory.

    The episode is planned exactly as ``grindcell episode`` plans it (same seed, zones and
    raster paths). Each zone's path is moved ``standoff_mm`` along the surface normal, solved
    again with mink (``PathIK``, warm-started from the planned contact solution and checked
    with the controller's model) and timed with ruckig at the zone's feed Ms at ``period_s``;
    zones follow one another through the planner's joint-space moves. Per sample: the joint
    references, the surface normal (minus the tool axis, which the IK holds along the
    normal), the force set-point F times the raster's lead ramp (set-points below the
    actuator's minimum are sent as 0: the spring holds the disc back) and the spindle speed
    Rs. The first ``SPIN_UP_S`` hold still while the spindle ramps up.

    Args:
        config: Episode config or TOML path; the shipped default episode when None.
        zones: Number of zones to dry-run, from the first.
        standoff_mm: Tool standoff along the normal [mm]; at least ``min_standoff_mm``.
        period_s: Control period [s].
        force_n: Fixed F for every zone [N]; None takes the decision maker's.
        spindle_rpm: Fixed Rs [rpm]; None takes the decision maker's.
        feed_mm_s: Fixed Ms [mm/s]; None takes the decision maker's.
        limits: Dry-run limits (the force minimum of the ramp); the shipped ones when None.

    Returns:
        The trajectory; ``meta`` lists the zones and their set-points.
    """
    cfg = config if isinstance(config, EpisodeConfig) else load_episode_config(config)
    limits = limits or HardwareLimits()
    ep = Episode(cfg, progress=False)
    plan, scene, robot = ep.plan, ep.scene, ep.robot
    check_range("dry_run.zones", zones, 1, len(plan.zones))
    check_range("dry_run.standoff_mm", standoff_mm, min_standoff_mm(ep), 200.0, "mm")
    setpoints = decision_setpoints(ep, zones, force_n, spindle_rpm, feed_mm_s)
    ik = cell_path_ik(scene, robot)
    timing = TimingConfig(control_dt_s=period_s)
    q_parts, f_parts, rs_parts, rows, q_prev, t = [], [], [], [], None, SPIN_UP_S
    for z, sp in zip(plan.zones, setpoints):
        CELL.check_force(sp.force_n)
        CELL.check_spindle(sp.spindle_rpm)
        path = standoff_path(z.path, standoff_mm)
        q_path = ik.solve_path(path, scene.to_world_m, scene.rotation, z.q[0], robot)
        tp = time_path(path, q_path, sp.feed_mm_s, robot.velocity_limit, q_start=q_prev, cfg=timing)
        force = sp.force_n * tp.force_scale
        f_parts.append(np.where(force >= limits.force.min_n, force, 0.0))
        q_parts.append(tp.q)
        rs_parts.append(np.full(len(tp.q), sp.spindle_rpm))
        duration = len(tp.q) * period_s
        rows.append({**sp.__dict__, "start_s": t, "duration_s": duration, "line_share": float(tp.on_line.mean())})
        q_prev, t = tp.q[-1], t + duration
    hold = max(1, round(SPIN_UP_S / period_s))
    q = np.vstack([np.repeat(q_parts[0][:1], hold, axis=0), *q_parts])
    force = np.concatenate([np.zeros(hold), *f_parts])
    rpm = np.concatenate([np.full(hold, setpoints[0].spindle_rpm), *rs_parts])
    kin = ControllerKinematics(robot)
    normal = np.array([-kin.tool_pose(qi)[1][:, 2] for qi in q])
    name = "default" if config is None else "given config" if isinstance(config, EpisodeConfig) else str(config)
    meta = {
        "source": f"episode ({name}) seed {cfg.seed}, zones 0-{zones - 1} of {len(plan.zones)}",
        "standoff_mm": float(standoff_mm),
        "zones": rows,
    }
    return StandoffTrajectory(period_s, q, normal, force, rpm, meta)
