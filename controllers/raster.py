"""Raster paths over a removal zone: parallel lines from plane slicing, snake order, leads.

Lines are the zone's sections by parallel planes whose normal is the cross direction
(default: the part's axis, so on a cabin section the lines are circumferential arcs and the
plane spacing is exactly the surface spacing). Spacing s = W (1 - overlap) from the footprint
width W at the smallest force (the narrowest footprint), and the outer lines lie s/2 inside
the zone's extent, so every zone vertex is within W/2 of a line. Lines run in snake order;
the tool keeps one tilt direction for the whole zone (x of the TCP along the first line's
feed) and alternate lines are ground with the pressed rim trailing instead of leading: the
stroke integral of the crescent footprint is the same both ways, and the wrist does not
swing 68 degrees between lines. Each line is extended by a lead-in and a lead-out of
``lead_mm`` along its end tangents: over the outer ``ramp_mm`` of a lead the force set-point
ramps between zero (the actuator's spring holds the disc clear) and F, and over the rest the
full force already acts, so that the footprint (about 6 mm long) has fully passed the zone's
edge points. Approach, transfer and retract run at ``clearance_mm`` along the normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from models.errors import ConfigError, check_range
from models.footprint import DiscGeometry, contact_footprint
from models.process import FORCE_RANGE_N

KIND_APPROACH, KIND_LEAD_IN, KIND_GRIND, KIND_LEAD_OUT, KIND_TRANSFER, KIND_RETRACT = range(6)
KIND_NAMES = ("approach", "lead_in", "grind", "lead_out", "transfer", "retract")


@dataclass(frozen=True)
class RasterConfig:
    """Raster planning settings.

    Attributes:
        overlap: Share of the footprint width that neighbouring lines share [-].
        waypoint_step_mm: Spacing of waypoints along a line [mm].
        lead_mm: Length of the lead-in and lead-out along the feed [mm].
        ramp_mm: Outer part of each lead over which the force ramps (0 to F, F to 0) [mm].
        clearance_mm: Approach, transfer and retract height along the normal [mm].
        cross_direction: Normal of the slicing planes in the part frame (lines run across it).
        margin_mm: How far the rastered area extends beyond the zone [mm]. 0 keeps the lines
            inside the zone (neighbours get only the footprint's overhang); about half the
            footprint width makes the removal uniform up to the zone's edge, at the cost of
            grinding that far into the surroundings (right for a zone bordered by masked or
            uncoated surface, wrong between zones of different allowance).
        phase: Shift of every slicing plane along the cross direction, in line spacings,
            -0.5 to 0.5. Overlapping footprints leave a ripple with the line spacing as period
            (a few % of a pass's depth); passes whose rasters are shifted against each other
            cancel it instead of deepening it at the same places (cell.episode picks them).
        grid_origin_mm: Position along the cross direction of a border between two lines of a
            common line grid [mm]: the planes then lie at ``origin + (k + 1/2 + phase) s`` for
            every k whose plane cuts the zone, so that zones cut from one region continue each
            other's spacing across their borders. None centres the lines on the zone.
        line_range_mm: With a grid origin, only the planes at offsets in [low, high) along the
            cross direction [mm]: the zone's own lines, whatever the faces given to slice
            (these may reach beyond the zone, so that a line next to its border still cuts
            faces). None keeps every plane that cuts the faces.
    """

    overlap: float = 0.58
    waypoint_step_mm: float = 5.0
    lead_mm: float = 12.0
    ramp_mm: float = 5.0
    clearance_mm: float = 25.0
    cross_direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    margin_mm: float = 0.0
    phase: float = 0.0
    grid_origin_mm: float | None = None
    line_range_mm: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        check_range("raster.overlap", self.overlap, 0.0, 0.9)
        check_range("raster.waypoint_step_mm", self.waypoint_step_mm, 0.2, 50.0, "mm")
        check_range("raster.lead_mm", self.lead_mm, 0.0, 200.0, "mm")
        check_range("raster.ramp_mm", self.ramp_mm, 0.0, self.lead_mm, "mm")
        check_range("raster.clearance_mm", self.clearance_mm, 2.0, 300.0, "mm")
        check_range("raster.margin_mm", self.margin_mm, 0.0, 100.0, "mm")
        check_range("raster.phase", self.phase, -0.5, 0.5)


def line_spacing_mm(cfg: RasterConfig, disc: DiscGeometry | None = None) -> float:
    """Line spacing s = W(F_min) (1 - overlap) [mm]."""
    return contact_footprint(FORCE_RANGE_N[0], disc).width_mm * (1.0 - cfg.overlap)


@dataclass(frozen=True)
class RasterLine:
    """One raster line across a zone, ordered along its feed.

    Attributes:
        points_mm: Surface points [mm], (K, 3).
        normals: Unit outward normals, (K, 3).
        tangents: Unit feed directions, (K, 3).
        offset_mm: Position of its slicing plane along the cross direction [mm].
    """

    points_mm: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    offset_mm: float

    @property
    def length_mm(self) -> float:
        """Arc length of the line [mm]."""
        return float(np.linalg.norm(np.diff(self.points_mm, axis=0), axis=1).sum())


@dataclass(frozen=True)
class ZonePath:
    """The tool path of one raster pass over a zone, in the part frame.

    Attributes:
        zone: Zone label.
        points_mm: TCP positions [mm], (P, 3).
        normals: Surface normal at each point (TCP z is -normal), (P, 3).
        x_axes: TCP x axis (tilt direction, from disc centre to pressed rim), (P, 3).
        kinds: Segment kind of the motion that ends at each point (KIND_*), (P,).
        line: Raster line index per point (-1 off the lines), (P,).
        spacing_mm: Line spacing [mm].
        lines: The raster lines, in snake order.
    """

    zone: int
    points_mm: np.ndarray
    normals: np.ndarray
    x_axes: np.ndarray
    kinds: np.ndarray
    line: np.ndarray
    spacing_mm: float
    lines: tuple[RasterLine, ...]


def _order_segments(seg: np.ndarray, faces: np.ndarray, mesh: trimesh.Trimesh, step: float) -> list:
    """Chain plane-section segments into runs along their principal direction, resampled."""
    mid = seg.mean(axis=1)
    centre = mid.mean(axis=0)
    axis = np.linalg.svd(mid - centre, full_matrices=False)[2][0]
    order = np.argsort((mid - centre) @ axis)
    mid, fn = mid[order], mesh.face_normals[faces[order]]
    gap = np.linalg.norm(np.diff(mid, axis=0), axis=1)
    cuts = np.flatnonzero(gap > 4.0 * max(np.median(gap), 1e-9)) + 1
    runs = []
    for m, n in zip(np.split(mid, cuts), np.split(fn, cuts)):
        if len(m) < 2:
            continue
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(m, axis=0), axis=1))])
        k = max(2, int(np.ceil(s[-1] / step)) + 1)
        si = np.linspace(0.0, s[-1], k)
        pts = np.column_stack([np.interp(si, s, m[:, j]) for j in range(3)])
        nrm = np.column_stack([np.interp(si, s, n[:, j]) for j in range(3)])
        runs.append((pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)))
    return runs


def raster_lines(mesh: trimesh.Trimesh, zone_vertices: np.ndarray, spacing_mm: float, cfg: RasterConfig) -> list:
    """Slice the zone's faces into raster lines (before snake ordering).

    Args:
        mesh: Part surface [mm].
        zone_vertices: Indices of the zone's vertices.
        spacing_mm: Line spacing [mm].
        cfg: Raster settings.

    Returns:
        RasterLine per plane and connected run, all fed in the same sense.
    """
    cross = np.asarray(cfg.cross_direction, dtype=float)
    cross /= np.linalg.norm(cross)
    inside = np.zeros(len(mesh.vertices), dtype=bool)
    inside[zone_vertices] = True
    face_ids = np.flatnonzero(inside[mesh.faces].all(axis=1))
    if face_ids.size == 0:
        raise ConfigError("zone has no complete face to raster")
    sub = mesh.submesh([face_ids], append=True, repair=False)
    proj = mesh.vertices[zone_vertices] @ cross
    lo, hi = float(proj.min()), float(proj.max())
    if cfg.grid_origin_mm is None:
        n_lines = max(1, int(np.ceil((hi - lo) / spacing_mm - 1e-9)))
        offsets = 0.5 * (lo + hi) + spacing_mm * (np.arange(n_lines) - 0.5 * (n_lines - 1) + cfg.phase)
    else:
        first = cfg.grid_origin_mm + spacing_mm * (0.5 + cfg.phase)
        k = np.arange(np.ceil((lo - first) / spacing_mm), np.floor((hi - first) / spacing_mm) + 1)
        offsets = first + spacing_mm * k
        offsets = offsets[(offsets > lo + 1e-6) & (offsets < hi - 1e-6)]
        if cfg.line_range_mm is not None:
            offsets = offsets[(offsets >= cfg.line_range_mm[0]) & (offsets < cfg.line_range_mm[1])]
    lines, ref = [], None
    for off in offsets:
        seg, faces = trimesh.intersections.mesh_plane(sub, cross, cross * off, return_faces=True)
        if len(seg) == 0:
            continue
        for pts, nrm in _order_segments(seg, faces, sub, cfg.waypoint_step_mm):
            tan = np.gradient(pts, axis=0)
            tan /= np.linalg.norm(tan, axis=1, keepdims=True)
            if ref is None:
                ref = tan[0]
            if tan[len(tan) // 2] @ ref < 0:  # one feed sense for all lines before snaking
                pts, nrm, tan = pts[::-1], nrm[::-1], -tan[::-1]
            lines.append(RasterLine(pts, nrm, tan, float(off)))
    return lines


def plan_zone(
    mesh: trimesh.Trimesh,
    zone: int,
    zone_vertices: np.ndarray,
    cfg: RasterConfig | None = None,
    disc: DiscGeometry | None = None,
) -> ZonePath:
    """Plan one raster pass over a zone: lines, snake order, leads, approach and retract.

    Args:
        mesh: Part surface [mm].
        zone: Zone label (for messages and the path).
        zone_vertices: Indices of the zone's vertices.
        cfg: Raster settings; defaults when None.
        disc: Disc geometry for the footprint width; default disc when None.

    Returns:
        The zone path.
    """
    cfg = cfg or RasterConfig()
    spacing = line_spacing_mm(cfg, disc)
    if cfg.margin_mm > 0:
        near = cKDTree(mesh.vertices[zone_vertices]).query(mesh.vertices, distance_upper_bound=cfg.margin_mm)[0]
        zone_vertices = np.flatnonzero(np.isfinite(near))
    lines = raster_lines(mesh, zone_vertices, spacing, cfg)
    if not lines:
        raise ConfigError(f"zone {zone}: the slicing planes do not cut it; check raster.cross_direction")
    pts, nrm, xax, kind, lid = [], [], [], [], []

    def add(p, n, x, k, i):
        pts.append(p), nrm.append(n), xax.append(x), kind.append(k), lid.append(i)

    snake = []
    for i, ln in enumerate(lines):
        fwd = i % 2 == 0
        p, n, t = (
            (ln.points_mm, ln.normals, ln.tangents)
            if fwd
            else (ln.points_mm[::-1], ln.normals[::-1], ln.tangents[::-1])
        )
        x = t  # TCP x keeps the zone's tilt sense on reversed lines
        feed = t if fwd else -t
        start_out = p[0] - cfg.lead_mm * feed[0]
        end_out = p[-1] + cfg.lead_mm * feed[-1]
        up = cfg.clearance_mm
        add(start_out + up * n[0], n[0], x[0], KIND_APPROACH if i == 0 else KIND_TRANSFER, -1)
        add(start_out, n[0], x[0], KIND_APPROACH if i == 0 else KIND_TRANSFER, i)
        for j in range(len(p)):
            add(p[j], n[j], x[j], KIND_LEAD_IN if j == 0 else KIND_GRIND, i)
        add(end_out, n[-1], x[-1], KIND_LEAD_OUT, i)
        add(end_out + up * n[-1], n[-1], x[-1], KIND_RETRACT if i == len(lines) - 1 else KIND_TRANSFER, -1)
        snake.append(RasterLine(p, n, feed, ln.offset_mm))
    x_axes = np.asarray(xax)
    normals = np.asarray(nrm)
    x_axes = x_axes - normals * np.sum(x_axes * normals, axis=1, keepdims=True)
    x_axes /= np.linalg.norm(x_axes, axis=1, keepdims=True)
    return ZonePath(zone, np.asarray(pts), normals, x_axes, np.asarray(kind), np.asarray(lid), spacing, tuple(snake))


_SWAP = {
    KIND_APPROACH: KIND_RETRACT,
    KIND_RETRACT: KIND_APPROACH,
    KIND_LEAD_IN: KIND_LEAD_OUT,
    KIND_LEAD_OUT: KIND_LEAD_IN,
    KIND_GRIND: KIND_GRIND,
    KIND_TRANSFER: KIND_TRANSFER,
}


def reversed_path(path: ZonePath) -> ZonePath:
    """The same pass run backwards: last line first, each line fed the other way.

    Alternating the raster's direction from pass to pass cancels, over pairs of passes, the
    gradient a wearing or loading paper leaves across the zone (first lines of a pass get the
    sharper paper). Kinds describe the motion that ends at each point, so they shift by one.

    Args:
        path: A zone path.

    Returns:
        The reversed path (same waypoints, tilt and lines).
    """
    n = len(path.kinds)
    kinds = np.empty(n, dtype=path.kinds.dtype)
    kinds[0] = KIND_APPROACH
    kinds[1:] = [_SWAP[int(k)] for k in path.kinds[:0:-1]]
    # points keep their line labels (a lead's outer end is labelled with its line, clearance points -1)
    return ZonePath(
        path.zone,
        path.points_mm[::-1].copy(),
        path.normals[::-1].copy(),
        path.x_axes[::-1].copy(),
        kinds,
        path.line[::-1].copy(),
        path.spacing_mm,
        path.lines[::-1],
    )
