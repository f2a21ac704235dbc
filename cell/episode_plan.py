"""Planning of a full-cell episode before anything moves: spray, gauge, zone, check, raster and IK.

Per coated region:
  1. the as-sprayed coat is drawn (models.spray) and the region's hidden removal factor;
  2. the region is gauged on its grid (models.gauge_map) and the readings interpolated over it;
  3. the region's raster line grid is fixed (one spacing, centred on the region), and the
     region is cut into zones: strips of whole raster lines whose excess ratio the feed can
     shape (models.tiles), so abutting zones continue each other's line spacing and their
     coverage adds up evenly across the border;
  4. the region is checked against the cell's limits (preflight): a coat that no sequence of
     passes could bring into band fails here, naming the region and the reason;
  5. every zone's raster pass is planned at every raster phase (the first and last strips
     run ``raster_margin_mm`` beyond the region's edge onto the masked surround, never into
     another region), solved with mink and checked (reach, joint limits, manipulability); a
     zone out of reach fails naming a placement of the part that reaches it (cell.placement).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cell import names
from cell.episode_config import EpisodeConfig, RegionSpec
from cell.part import CabinPart, in_box, unrolled
from cell.placement import solve_reachable
from cell.preflight import check_region, check_zone
from controllers.ik import PathIK
from controllers.raster import RasterConfig, ZonePath, line_spacing_mm, plan_zone
from models.errors import ConfigError
from models.field import ThicknessField
from models.gauge import measure
from models.gauge_map import grid_points, interpolate
from models.process import BAND_MM
from models.spray import patch_field, spray_field
from models.surface import vertex_areas
from models.tiles import tile_region
from models.zone_pass import ZonePassModel

Q_GUESS = np.array([3.0, -1.5, 1.9, -1.9, -1.57, 0.0])
"""Arm posture the first IK starts from: elbow up, tool down over the bench [rad]."""
BASE_THICKNESS_MM = 2.5
"""Coating outside the coated regions (masked, not a target; it only takes the raster's overrun) [mm]."""
AIM_MM = 0.5 * BAND_MM
"""Residual above target the zoning and the feed schedule work towards: the band's middle [mm]."""


@dataclass(frozen=True)
class PlannedZone:
    """A zone ready to grind: its path solved and checked.

    Attributes:
        label: Zone label (unique over the part).
        region: The region it belongs to.
        vertices: Its vertex indices.
        gauge: Its gauge-point vertex indices.
        path: The raster pass at phase 0 (part frame, mm).
        q: Arm joint angles per path waypoint [rad], (P, 6).
        k_factor: The region's hidden removal factor (simulator truth; not for the decision maker).
        variants: The pass at every raster phase of the config, (phase, path, q) each; the
            first is ``path`` and ``q``.
        region_index: Index of its region in the plan.
    """

    label: int
    region: RegionSpec
    vertices: np.ndarray
    gauge: np.ndarray
    path: ZonePath
    q: np.ndarray
    k_factor: float
    variants: tuple = ()
    region_index: int = 0


@dataclass(frozen=True)
class RegionPlan:
    """A coated region as planned.

    Attributes:
        spec: Its settings.
        vertices: Its vertex indices.
        uv_mm: Surface coordinates of those vertices (u across the lines, v along) [mm], (M, 2).
        gauge: Its gauge-point vertex indices (the zones' together).
        zones: Indices of its zones in ``EpisodePlan.zones``, in the order of the strips.
        k_factor: Hidden removal factor (simulator truth).
    """

    spec: RegionSpec
    vertices: np.ndarray
    uv_mm: np.ndarray
    gauge: np.ndarray
    zones: tuple[int, ...]
    k_factor: float


@dataclass(frozen=True)
class EpisodePlan:
    """Everything decided before motion.

    Attributes:
        field: The part's thickness field (the simulator's truth).
        zones: Every zone of the part, region by region.
        regions: The regions.
        target_mm: Target per vertex [mm], NaN outside the regions, (V,).
        uv_mm: 2-D surface coordinates of every vertex [mm], (V, 2): the unroll (axial, arc) on
            the generated section, the projection on the part's best-fit plane on a user mesh.
        q_home: Posture at the start of the first pass [rad].
        zone_model: Zone pass model on the raster's line spacing.
        owner: Region index of every vertex, -1 outside the regions, (V,).
    """

    field: ThicknessField
    zones: list[PlannedZone]
    regions: list[RegionPlan]
    target_mm: np.ndarray
    uv_mm: np.ndarray
    q_home: np.ndarray
    zone_model: ZonePassModel
    owner: np.ndarray | None = None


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


def sprayed(r: RegionSpec, uv_mm: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """As-sprayed thickness of a region's vertices by its coat model [mm]."""
    if r.coat == "patches":
        return patch_field(uv_mm, r.thickness_mm, rng, patches=r.patches, blend_mm=r.patch_blend_mm)
    return spray_field(uv_mm, r.thickness_mm, rng, r.spray_model())


def line_grid_origin(u_mm: np.ndarray, spacing_mm: float) -> float:
    """u of a line border of the region's grid: lines centred on the region's extent across them [mm]."""
    lo, hi = float(u_mm.min()), float(u_mm.max())
    n = max(1, int(np.ceil((hi - lo) / spacing_mm - 1e-9)))
    return 0.5 * (lo + hi) - 0.5 * n * spacing_mm


@dataclass(frozen=True)
class _Draft:
    """A region sprayed, gauged, checked and zoned, before its rasters are planned."""

    spec: RegionSpec
    index: int
    vertices: np.ndarray
    uv_mm: np.ndarray
    gauge: np.ndarray
    k_factor: float
    line_origin_mm: float
    strips: tuple[tuple[np.ndarray, float, float], ...]


def _draft_region(r: RegionSpec, index: int, rv, uv, xyz, thickness, cfg, model, spacing, rng) -> _Draft:
    """Spray a region, draw its hidden factor, gauge it, check it and cut it into zone strips.

    ``uv`` are the region's surface coordinates [mm], ``xyz`` its vertices in the part's frame [mm]
    (what the checks' messages name)."""
    thickness[rv] = sprayed(r, uv, rng)
    k_factor = float(rng.uniform(*cfg.k_factor_range))
    local = grid_points(uv, cfg.gauge_grid_mm, cfg.gauge_edge_inset_mm)
    readings = measure(thickness[rv[local]], rng, cfg.gauge_sigma_mm)
    estimate = interpolate(uv[local], readings, uv, cfg.gauge_interpolation, cfg.gauge_sigma_mm)
    origin = line_grid_origin(uv[:, 0], spacing)
    check_region(r, uv, xyz[local], readings, model, cfg, spacing)
    excess = estimate - r.target_mm - AIM_MM
    tiles = tile_region(uv, excess, cfg.zone_max_ratio, cfg.zone_min_size_mm, origin, spacing, axes=(0,))
    gauge_mask = np.zeros(len(rv), bool)
    gauge_mask[local] = True
    for t in tiles:
        check_zone(r, t, uv, gauge_mask, xyz, cfg.mesh)
    strips = tuple((t.members, t.lo_mm[0], t.hi_mm[0]) for t in tiles)
    return _Draft(r, index, rv, uv, rv[local], k_factor, origin, strips)


def plan_episode(scene, robot, cfg: EpisodeConfig, rng: np.random.Generator, part=None) -> EpisodePlan:
    """Spray, gauge and zone the part, check it, and plan and solve every zone's raster pass.

    Args:
        scene: The cell scene.
        robot: The controller's Pinocchio model (for the checks).
        cfg: Episode settings.
        rng: The episode's generator.
        part: The part's regions and surface coordinates (cell.part.CabinPart or MeshPart);
            None: the generated section of ``scene``.

    Returns:
        The plan. Raises ConfigError (region, reason) or UnreachablePose (zone, line,
        position) before any motion.
    """
    mesh = scene.mesh_mm
    v = np.asarray(mesh.vertices)
    part = CabinPart(mesh) if part is None else part
    thickness = np.full(len(v), BASE_THICKNESS_MM)
    target = np.full(len(v), np.nan)
    owner = np.full(len(v), -1)
    spacing = line_spacing_mm(RasterConfig())
    model = ZonePassModel(spacing)
    drafts = []
    for ri, r in enumerate(cfg.regions):
        rv = part.select(r)
        if np.any(owner[rv] >= 0):
            raise ConfigError(f"region.{r.name} overlaps region.{cfg.regions[int(owner[rv].max())].name}")
        owner[rv] = ri
        target[rv] = r.target_mm
        drafts.append(_draft_region(r, ri, rv, part.uv(ri)[rv], v[rv], thickness, cfg, model, spacing, rng))
    field = ThicknessField(v, mesh.vertex_normals, thickness, np.full(len(v), -1), vertex_areas(mesh))
    ik = cell_path_ik(scene, robot)
    zones, regions, q = [], [], Q_GUESS
    for d in drafts:
        first = len(zones)
        for si, (members, u_lo, u_hi) in enumerate(d.strips):
            label = len(zones)
            zv = d.vertices[members]
            field.zone[zv] = label
            lines, sliced = _strip_raster(part, owner, d, u_lo, u_hi, si, cfg.raster_margin_mm, spacing)
            variants = []
            for phase in raster_phases(cfg.raster_phases):
                rc = RasterConfig(
                    cross_direction=part.cross_direction(d.index),
                    phase=phase,
                    grid_origin_mm=d.line_origin_mm,
                    line_range_mm=lines,
                )
                path = plan_zone(mesh, label, sliced, rc)
                variants.append((phase, path, solve_reachable(ik, path, scene, robot, q, cfg)))
            q = variants[0][2][-1]
            gauge = np.intersect1d(d.gauge, zv)
            _, path, qs = variants[0]
            zones.append(PlannedZone(label, d.spec, zv, gauge, path, qs, d.k_factor, tuple(variants), d.index))
        regions.append(RegionPlan(d.spec, d.vertices, d.uv_mm, d.gauge, tuple(range(first, len(zones))), d.k_factor))
    return EpisodePlan(field, zones, regions, target, part.map_uv(), zones[0].q[0], model, owner)


def _strip_raster(part, owner, d: _Draft, u_lo: float, u_hi: float, si: int, margin_mm: float, spacing: float):
    """The range of line offsets a zone strip owns, and the vertices its raster is sliced over.

    A strip owns the lines of the region's grid between its borders; the first and last strips
    also the lines up to ``margin_mm`` beyond the region's edges, onto the masked surround (never
    another region). The faces sliced reach a line spacing beyond the owned range, so that a line
    next to a border still cuts faces on both of its sides.
    """
    r, first, last = d.spec, si == 0, si == len(d.strips) - 1
    lines = (u_lo - margin_mm if first else u_lo, u_hi + margin_mm if last else u_hi)
    u = part.uv(d.index)[:, 0]
    surround = (owner < 0) & part.surround(d.index, r, margin_mm)
    near = (u >= lines[0] - spacing) & (u <= lines[1] + spacing)
    return lines, np.flatnonzero(near & ((owner == d.index) | surround))


__all__ = [
    "AIM_MM",
    "BASE_THICKNESS_MM",
    "EpisodePlan",
    "PlannedZone",
    "RegionPlan",
    "cell_path_ik",
    "in_box",
    "plan_episode",
    "raster_phases",
    "unrolled",
]
