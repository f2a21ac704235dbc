"""Planning of a full-cell episode before anything moves: spray, gauge, zone, raster and IK."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cell import names
from cell.episode_config import EpisodeConfig, RegionSpec
from controllers.ik import PathIK
from controllers.raster import RasterConfig, ZonePath, plan_zone
from models.errors import ConfigError
from models.field import ThicknessField
from models.gauge import measure
from models.process import BAND_MM
from models.surface import vertex_areas
from models.zone_pass import ZonePassModel
from models.zoning import CoatedRegion, Zone, removal_zones, sprayed_thickness

Q_GUESS = np.array([3.0, -1.5, 1.9, -1.9, -1.57, 0.0])
"""Arm posture the first IK starts from: elbow up, tool down over the bench [rad]."""
BASE_THICKNESS_MM = 2.5
"""Coating outside the coated regions (not ground; it only takes the raster's overspill) [mm]."""


@dataclass(frozen=True)
class PlannedZone:
    """A zone ready to grind: its path solved and checked.

    Attributes:
        label: Zone label.
        region: The region it belongs to.
        vertices: Its vertex indices.
        gauge: Its gauge-point vertex indices.
        path: The raster pass (part frame, mm).
        q: Arm joint angles per path waypoint [rad], (P, 6).
        k_factor: The region's hidden removal factor (simulator truth; not for the decision maker).
        variants: The pass at every raster phase of the config, (phase, path, q) each; the
            first is ``path`` and ``q`` (phase 0).
    """

    label: int
    region: RegionSpec
    vertices: np.ndarray
    gauge: np.ndarray
    path: ZonePath
    q: np.ndarray
    k_factor: float
    variants: tuple = ()


@dataclass(frozen=True)
class EpisodePlan:
    """Everything decided before motion."""

    field: ThicknessField
    zones: list[PlannedZone]
    target_mm: np.ndarray
    q_home: np.ndarray
    zone_model: ZonePassModel


def unrolled(vertices_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axial and arc coordinates of cabin-frame points [mm] (arc through the apex at +z)."""
    v = np.asarray(vertices_mm)
    r = np.hypot(v[:, 1], v[:, 2])
    return v[:, 0], np.arctan2(v[:, 1], v[:, 2]) * r


def region_vertices(vertices_mm: np.ndarray, r: RegionSpec) -> np.ndarray:
    """Indices of the vertices inside a region's axial and arc ranges."""
    axial, arc = unrolled(vertices_mm)
    inside = (axial >= r.axial_mm[0]) & (axial <= r.axial_mm[1]) & (arc >= r.arc_mm[0]) & (arc <= r.arc_mm[1])
    idx = np.flatnonzero(inside)
    if idx.size == 0:
        raise ConfigError(f"region.{r.name}: no surface vertex lies in axial_mm {r.axial_mm} x arc_mm {r.arc_mm}")
    return idx


def _merge_small(zones: list[Zone], min_points: int, vertices: np.ndarray) -> list[Zone]:
    """Merge zones with fewer than ``min_points`` gauge points into their nearest zone."""
    zones = list(zones)
    while len(zones) > 1:
        small = [i for i, z in enumerate(zones) if len(z.gauge) < min_points]
        if not small:
            break
        i = small[0]
        zs = zones.pop(i)
        dist = [np.min(np.linalg.norm(vertices[zs.gauge][:, None] - vertices[z.gauge][None], axis=2)) for z in zones]
        j = int(np.argmin(dist))
        zj = zones[j]
        gauge = np.concatenate([zj.gauge, zs.gauge])
        allowance = (zj.allowance_mm * len(zj.gauge) + zs.allowance_mm * len(zs.gauge)) / len(gauge)
        zones[j] = Zone(
            zj.label,
            zj.region,
            np.concatenate([zj.vertices, zs.vertices]),
            gauge,
            allowance,
            max(zj.spread_mm, zs.spread_mm, abs(zj.allowance_mm - zs.allowance_mm)),
        )
    return zones


def cell_path_ik(scene, robot) -> PathIK:
    """The path IK of the cell's arm, tool frame and force actuator, under the arm's speed limits."""
    return PathIK(
        scene.model,
        names.ARM_JOINTS,
        names.TCP_SITE,
        names.STROKE_JOINT,
        velocity_limits=dict(zip(names.ARM_JOINTS, robot.velocity_limit)),
    )


def raster_phases(n: int) -> list[float]:
    """``n`` raster phases 1/n of a line spacing apart, centred on 0 (each raster stays within
    (n - 1) / 2n of a spacing of the centred one, so the zone's edges keep their coverage)."""
    return [(j - 0.5 * (n - 1)) / n for j in range(n)]


def plan_episode(scene, robot, cfg: EpisodeConfig, rng: np.random.Generator, min_gauge_points: int = 4) -> EpisodePlan:
    """Spray, gauge and zone the part, and plan and check every zone's raster pass.

    Args:
        scene: The cell scene.
        robot: The controller's Pinocchio model (for the checks).
        cfg: Episode settings.
        rng: The episode's generator.
        min_gauge_points: Zones with fewer gauge points are merged into a neighbour.

    Returns:
        The plan. Raises UnreachablePose (zone, line, position) before any motion.
    """
    mesh = scene.mesh_mm
    v = np.asarray(mesh.vertices)
    thickness = np.full(len(v), BASE_THICKNESS_MM)
    target = np.full(len(v), np.nan)
    label = np.full(len(v), -1)
    hidden, zones = {}, []
    for r in cfg.regions:
        rv = region_vertices(v, r)
        if np.any(label[rv] >= 0):
            raise ConfigError(f"region.{r.name} overlaps another region")
        cr = CoatedRegion(
            r.name, r.coating, r.target_mm, r.grit, r.thickness_mm, (tuple(v[rv].min(0)), tuple(v[rv].max(0)))
        )
        thickness[rv] = sprayed_thickness(v[rv], cr, rng, patches=r.patches)
        target[rv] = r.target_mm
        label[rv] = 0
        hidden[r.name] = float(rng.uniform(*cfg.k_factor_range))
        measured = measure(thickness, rng, cfg.gauge_sigma_mm)
        made = removal_zones(v, cr, rv, measured, cfg.zone_spread_fraction * BAND_MM, first_label=len(zones))
        made = _merge_small(made, min_gauge_points, v)
        zones.extend((r, z) for z in made)
    for i, (_, z) in enumerate(zones):
        label[z.vertices] = i
    field = ThicknessField(v, mesh.vertex_normals, thickness, label, vertex_areas(mesh))
    ik = cell_path_ik(scene, robot)
    planned, q = [], Q_GUESS
    for i, (r, z) in enumerate(zones):
        variants = []
        for phase in raster_phases(cfg.raster_phases):
            path = plan_zone(mesh, i, z.vertices, RasterConfig(margin_mm=cfg.raster_margin_mm, phase=phase))
            qs = ik.solve_path(path, scene.to_world_m, scene.rotation, q, robot)
            variants.append((phase, path, qs))
        q = variants[0][2][-1]
        _, path, qs = variants[0]
        planned.append(PlannedZone(i, r, z.vertices, z.gauge, path, qs, hidden[r.name], tuple(variants)))
    q_home = planned[0].q[0]
    return EpisodePlan(field, planned, target, q_home, ZonePassModel(planned[0].path.spacing_mm))
