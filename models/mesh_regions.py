"""Coated regions on a general part mesh: selection, surface coordinates and the mesh checks.

A region on a user's mesh is given in the mesh's own frame [mm]: an axis-aligned box, a
polygon seen along one of the frame's axes, or the vertices carrying one value of a
per-vertex label (a PLY property). Its surface coordinates are the projection onto its
best-fit plane, ``u = p . e_u`` and ``v = p . e_v`` with ``e_u``, ``e_v`` orthonormal in the
plane whose normal is the region's area-weighted mean vertex normal: ``u`` is a plain linear
function of the point, so the raster's slicing planes (normal ``e_u``) sit exactly at the
``u`` of the zone strips' line grid, as the axis does on a generated section. The lines run
along ``e_v``: the mesh axis along which the region extends furthest. On a gently curved panel (a slope of
20 degrees shortens distances by 6 %) this is close to the surface's own arc length; a part
curved further than ``MAX_TILT_DEG`` from its plane needs smaller regions.

Each check raises a MeshError that names the file, the region and the fix, before any motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from models.errors import MeshError
from models.footprint import contact_footprint
from models.process import FORCE_RANGE_N

AXES = {"x": (1, 2), "y": (0, 2), "z": (0, 1)}
"""Coordinates a polygon is given in, by the axis it is seen along (``"z"``: (x, y))."""
FOOTPRINT_SAMPLES = 4
"""Vertices a region's mesh must place across the narrowest footprint (at the smallest force) [-]."""
MAX_TILT_DEG = 60.0
"""Largest angle between a region vertex's normal and the region's plane normal [deg]."""


def footprint_edge_limit_mm() -> float:
    """Longest edge a region may have: the narrowest footprint's width over FOOTPRINT_SAMPLES [mm]."""
    return contact_footprint(FORCE_RANGE_N[0]).width_mm / FOOTPRINT_SAMPLES


def in_box(vertices_mm: np.ndarray, box_mm) -> np.ndarray:
    """Whether each vertex lies in the closed box ``[[x0, y0, z0], [x1, y1, z1]]`` [mm], (V,) bool."""
    v = np.asarray(vertices_mm, dtype=float)
    lo, hi = np.asarray(box_mm, dtype=float)
    return np.all((v >= lo) & (v <= hi), axis=1)


def in_polygon(vertices_mm: np.ndarray, polygon_mm, axis: str = "z") -> np.ndarray:
    """Whether each vertex, seen along ``axis``, lies inside a simple polygon (even-odd rule).

    Args:
        vertices_mm: Mesh vertices [mm], (V, 3).
        polygon_mm: Polygon corners in the two other coordinates, in order [mm], (K, 2), K >= 3.
        axis: ``"x"``, ``"y"`` or ``"z"``: the polygon is in (y, z), (x, z) or (x, y).

    Returns:
        (V,) bool. A vertex exactly on an edge may fall either side.
    """
    a, b = AXES[axis]
    p = np.asarray(vertices_mm, dtype=float)[:, [a, b]]
    poly = np.asarray(polygon_mm, dtype=float)
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    inside = np.zeros(len(p), dtype=bool)
    for i in range(len(poly)):  # one ray crossing test per edge, vectorised over the vertices
        straddle = (y0[i] > p[:, 1]) != (y1[i] > p[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x0[i] + (p[:, 1] - y0[i]) * (x1[i] - x0[i]) / (y1[i] - y0[i])
        inside ^= straddle & (p[:, 0] < x_cross)
    return inside


@dataclass(frozen=True)
class RegionFrame:
    """A region's best-fit plane: surface coordinates ``(p . e_u, p . e_v)`` [mm].

    Attributes:
        e_u: Unit axis across the raster lines (the slicing planes' normal), (3,).
        e_v: Unit axis along the raster lines, (3,).
        normal: Unit plane normal, to the coated side, (3,); ``e_u x e_v = normal``.
    """

    e_u: np.ndarray
    e_v: np.ndarray
    normal: np.ndarray

    def uv(self, points_mm: np.ndarray) -> np.ndarray:
        """Surface coordinates of points [mm], (N, 2)."""
        p = np.asarray(points_mm, dtype=float)
        return np.column_stack([p @ self.e_u, p @ self.e_v])


def region_frame(mesh: trimesh.Trimesh, vertices: np.ndarray) -> RegionFrame:
    """The best-fit plane of a region's vertices: normal from their area-weighted normals.

    ``e_v`` (along the lines) is the axis of the mesh frame, projected into the plane, along
    which the region extends furthest (the lines run along the longer extent, so there are
    fewer of them, and on a box-shaped region they run along its edges); an axis within 30
    degrees of the normal is not taken (at most one can be).

    Args:
        mesh: The part [mm].
        vertices: The region's vertex indices.

    Returns:
        The frame.
    """
    idx = np.asarray(vertices)
    areas = np.zeros(len(mesh.vertices))
    np.add.at(areas, mesh.faces.ravel(), np.repeat(mesh.area_faces / 3.0, 3))
    n = (np.asarray(mesh.vertex_normals)[idx] * areas[idx, None]).sum(axis=0)
    n /= np.linalg.norm(n)
    p = np.asarray(mesh.vertices)[idx]
    best, ev = -1.0, None
    for axis in np.eye(3):
        a = axis - (axis @ n) * n
        if np.linalg.norm(a) < 0.5:
            continue
        a /= np.linalg.norm(a)
        extent = float(np.ptp(p @ a))
        if extent > best + 1e-9:
            best, ev = extent, a
    eu = np.cross(ev, n)
    return RegionFrame(eu, ev, n)


def along_lines_surround(uv_region: np.ndarray, uv_all: np.ndarray, margin_mm: float, tol_mm: float) -> np.ndarray:
    """Vertices within ``margin_mm`` across the lines (u) of a region vertex at nearly the same v.

    The region widened across the raster lines only, as the axial margin widens a region of
    the generated section: its outer lines may run onto that surround, while along the lines
    the leads carry the tool past the region's edge.

    Args:
        uv_region: The region's surface coordinates [mm], (M, 2).
        uv_all: Surface coordinates of the candidates [mm], (V, 2).
        margin_mm: How far across the lines [mm].
        tol_mm: How close in v a region vertex must be [mm] (about the mesh's edge length).

    Returns:
        (V,) bool.
    """
    if margin_mm <= 0.0:
        return np.zeros(len(uv_all), dtype=bool)
    scale = np.array([1.0, margin_mm / tol_mm])  # Chebyshev ball: |du| <= margin and |dv| <= tol
    d, _ = cKDTree(uv_region * scale).query(uv_all * scale, p=np.inf, distance_upper_bound=margin_mm)
    return np.isfinite(d)


def check_region_mesh(mesh: trimesh.Trimesh, vertices: np.ndarray, frame: RegionFrame, where: str, loops=None) -> None:
    """Refuse a region with a hole, normals that flip or bend away, or edges too coarse for the tool.

    Args:
        mesh: The part [mm].
        vertices: The region's vertex indices.
        frame: Its best-fit plane.
        where: ``mesh file 'part.stl', region 'A'`` for the messages.
        loops: The mesh's inner_loops, when already found (they are the same for every region).
    """
    _check_holes(mesh, vertices, where, loops)
    normals = np.asarray(mesh.vertex_normals)[vertices]
    tilt = np.degrees(np.arccos(np.clip(normals @ frame.normal, -1.0, 1.0)))
    if tilt.max() > 90.0:
        share = float((tilt > 90.0).mean())
        raise MeshError(
            f"{where}: the normals of {share:.1%} of its vertices point against the others' (flipped "
            "faces, or a region that wraps round the part); the face normals must point to the coated "
            "side: fix the winding of those faces (e.g. trimesh.repair.fix_normals) or split the region"
        )
    if tilt.max() > MAX_TILT_DEG:
        raise MeshError(
            f"{where}: it curves {tilt.max():.0f} deg away from its best-fit plane; allowed at most "
            f"{MAX_TILT_DEG:g} deg (its surface coordinates are a projection onto that plane): split it "
            "into smaller regions"
        )
    inside = np.zeros(len(mesh.vertices), dtype=bool)
    inside[vertices] = True
    edges = mesh.edges_unique
    length = mesh.edges_unique_length[inside[edges].all(axis=1)]
    limit = footprint_edge_limit_mm()
    if length.size and np.percentile(length, 95) > limit:
        raise MeshError(
            f"{where}: the mesh is too coarse for the tool's footprint: {float((length > limit).mean()):.0%} "
            f"of its edges are longer than {limit:.1f} mm (longest {length.max():.1f} mm), a quarter of the "
            f"narrowest footprint ({contact_footprint(FORCE_RANGE_N[0]).width_mm:.0f} mm across at "
            f"{FORCE_RANGE_N[0]:g} N); subdivide the mesh to edges of at most {limit:.1f} mm (e.g. "
            "trimesh.remesh.subdivide_to_size) or export it finer"
        )


def check_faces_tool(world_normal: np.ndarray, where: str) -> None:
    """Refuse a region whose coated side faces downward in the cell (normals flipped or upside down).

    Args:
        world_normal: The region's plane normal in the world frame (z up), (3,).
        where: The file and region, for the message.
    """
    if world_normal[2] < 0.0:
        raise MeshError(
            f"{where}: its face normals point down (mean normal ({world_normal[0]:.2f}, {world_normal[1]:.2f}, "
            f"{world_normal[2]:.2f}) in the cell), away from the tool, which works from above: the normals "
            "are flipped (reverse the faces' winding, e.g. trimesh's mesh.invert()) or the part is placed "
            "upside down (episode.mesh_rotation_deg)"
        )


def inner_loops(mesh: trimesh.Trimesh) -> list[tuple[np.ndarray, float]]:
    """The mesh's holes: every boundary loop but the longest of its sheet, (vertices, length [mm]) each."""
    border = mesh.edges_sorted[trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)]
    if len(border) == 0:
        return []
    loops = [np.asarray(loop) for loop in trimesh.graph.connected_components(border, min_len=1)]
    lengths = [_loop_length(mesh, border, loop) for loop in loops]
    sheets = trimesh.graph.connected_components(mesh.edges, min_len=1, nodes=np.arange(len(mesh.vertices)))
    sheet_of = np.empty(len(mesh.vertices), dtype=np.intp)
    for i, sheet in enumerate(sheets):
        sheet_of[sheet] = i
    outer: dict[int, int] = {}
    for i, loop in enumerate(loops):
        sheet = int(sheet_of[loop[0]])
        if sheet not in outer or lengths[i] > lengths[outer[sheet]]:
            outer[sheet] = i
    keep = set(outer.values())
    return [(loop, lengths[i]) for i, loop in enumerate(loops) if i not in keep]


def _check_holes(mesh: trimesh.Trimesh, vertices: np.ndarray, where: str, loops) -> None:
    """Refuse a region that holds a hole: a boundary loop other than its sheet's outer one."""
    inside = np.zeros(len(mesh.vertices), dtype=bool)
    inside[vertices] = True
    for loop, length in inner_loops(mesh) if loops is None else loops:
        if not inside[loop].any():
            continue
        at = mesh.vertices[loop].mean(axis=0)
        raise MeshError(
            f"{where}: the mesh has a hole in the region (a boundary loop of {len(loop)} vertices, "
            f"{length:.0f} mm round, about ({at[0]:.0f}, {at[1]:.0f}, {at[2]:.0f}) mm); the tool would "
            "fall into it: fill the hole (e.g. trimesh.repair.fill_holes, MeshLab's Close Holes) or leave "
            "it out of the region"
        )


def _loop_length(mesh: trimesh.Trimesh, border: np.ndarray, loop) -> float:
    """Length of the border edges whose ends belong to one loop [mm]."""
    member = np.zeros(len(mesh.vertices), dtype=bool)
    member[np.asarray(loop)] = True
    e = border[member[border].all(axis=1)]
    return float(np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1).sum())


__all__ = [
    "AXES",
    "FOOTPRINT_SAMPLES",
    "MAX_TILT_DEG",
    "RegionFrame",
    "along_lines_surround",
    "check_faces_tool",
    "check_region_mesh",
    "footprint_edge_limit_mm",
    "in_box",
    "in_polygon",
    "inner_loops",
    "region_frame",
]
