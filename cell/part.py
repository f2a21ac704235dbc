"""The part an episode grinds: the generated cabin section or the user's own mesh, and its regions.

Planning needs three things of a region (cell.episode_plan): its vertices, surface coordinates
``(u, v)`` of every vertex in which ``u`` runs across the raster lines and is the offset of the
raster's slicing planes along ``cross_direction``, and the surround its outer lines may run
onto. On the generated section these are the unroll (axial, arc through the apex) and the
section's axis, as they always were (``CabinPart``). On a user mesh each region has its own
best-fit plane (models.mesh_regions) and is checked there before anything moves: a hole in it,
normals that point away from the tool, a mesh too coarse for the footprint (``MeshPart``).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh

from cell.area import REGION_KEY, UV_KEY
from cell.scene import CellScene, SceneConfig, build_scene
from models.cabin import load_surface_mesh
from models.errors import ConfigError
from models.mesh_regions import (
    along_lines_surround,
    check_faces_tool,
    check_region_mesh,
    in_polygon,
    inner_loops,
    region_frame,
)
from models.mesh_regions import in_box as in_mesh_box

AXIS = (1.0, 0.0, 0.0)
"""The generated section's axis in its frame: the raster planes' normal there."""
SURROUND_NORMAL_COS = 0.5
"""On a user mesh, the surround a region's raster may run onto faces the region's way within 60 deg."""


def unrolled(vertices_mm: np.ndarray) -> np.ndarray:
    """Axial and arc coordinates of cabin-frame points [mm], (N, 2) (arc through the apex at +z)."""
    v = np.asarray(vertices_mm)
    r = np.hypot(v[:, 1], v[:, 2])
    return np.column_stack([v[:, 0], np.arctan2(v[:, 1], v[:, 2]) * r])


def _mm(x: float) -> str:
    """A coordinate to the millimetre, without a ``-0``."""
    return f"{round(float(x))}"


def point_words(point_mm, mesh: str | None) -> str:
    """Where a point of the part lies, in the coordinates the episode file gives its regions in.

    Args:
        point_mm: The point in the part's frame [mm], (3,).
        mesh: The user mesh file (``episode.mesh``), or None for the generated section.

    Returns:
        ``axial A mm, arc S mm`` (the unroll of region ``axial_mm`` and ``arc_mm``) on the generated
        section; ``x X, y Y, z Z mm in the frame of mesh file 'part.stl'`` (the coordinates of
        region ``box_mm`` and ``polygon_mm``) on a user mesh.
    """
    p = np.asarray(point_mm, dtype=float).reshape(3)
    if mesh is None:
        axial, arc = unrolled(p[None])[0]
        return f"axial {_mm(axial)} mm, arc {_mm(arc)} mm"
    return f"x {_mm(p[0])}, y {_mm(p[1])}, z {_mm(p[2])} mm in the frame of mesh file {str(mesh)!r}"


def span_words(points_mm, mesh: str | None) -> str:
    """The extent of a set of the part's points, in the coordinates of ``point_words``.

    Args:
        points_mm: Points in the part's frame [mm], (N, 3), N >= 1.
        mesh: The user mesh file, or None for the generated section.

    Returns:
        ``axial A0 to A1 mm, arc S0 to S1 mm``, or ``x X0 to X1, y Y0 to Y1, z Z0 to Z1 mm in the
        frame of mesh file 'part.stl'``.
    """
    p = np.asarray(points_mm, dtype=float).reshape(-1, 3)
    c = unrolled(p) if mesh is None else p
    lo, hi = c.min(axis=0), c.max(axis=0)
    names = ("axial", "arc") if mesh is None else ("x", "y", "z")
    parts = [f"{n} {_mm(a)} to {_mm(b)}" for n, a, b in zip(names, lo, hi, strict=True)]
    if mesh is None:
        return ", ".join(f"{q} mm" for q in parts)
    return f"{', '.join(parts)} mm in the frame of mesh file {str(mesh)!r}"


def in_box(uv_mm: np.ndarray, r) -> np.ndarray:
    """Whether each unrolled point lies inside a region's axial and arc ranges."""
    u, v = uv_mm[:, 0], uv_mm[:, 1]
    return (u >= r.axial_mm[0]) & (u <= r.axial_mm[1]) & (v >= r.arc_mm[0]) & (v <= r.arc_mm[1])


class CabinPart:
    """The generated cabin section: regions by axial and arc ranges of its unroll."""

    uv_axes = ("axial", "arc")

    def __init__(self, mesh_mm: trimesh.Trimesh):
        self.uv_all = unrolled(np.asarray(mesh_mm.vertices))

    def select(self, r) -> np.ndarray:
        """The region's vertex indices; ConfigError if none."""
        rv = np.flatnonzero(in_box(self.uv_all, r))
        if rv.size == 0:
            raise ConfigError(f"region.{r.name}: no surface vertex lies in axial_mm {r.axial_mm} x arc_mm {r.arc_mm}")
        return rv

    def uv(self, index: int) -> np.ndarray:
        """Surface coordinates of every vertex in region ``index``'s frame [mm], (V, 2)."""
        return self.uv_all

    def cross_direction(self, index: int) -> tuple[float, float, float]:
        """Normal of region ``index``'s raster planes in the part frame."""
        return AXIS

    def surround(self, index: int, r, margin_mm: float) -> np.ndarray:
        """Vertices a region's outer raster lines may run onto (before leaving out other regions), (V,)."""
        u, v = self.uv_all[:, 0], self.uv_all[:, 1]
        out = (v >= r.arc_mm[0]) & (v <= r.arc_mm[1])
        return out & (u >= r.axial_mm[0] - margin_mm) & (u <= r.axial_mm[1] + margin_mm)

    def map_uv(self) -> np.ndarray:
        """2-D coordinates of every vertex for the plan and the maps [mm], (V, 2)."""
        return self.uv_all

    def layout(self, regions, owner: np.ndarray) -> None:
        """None: the recording's region layout is the unroll's (cell.surface_summary.surface_layout)."""
        return None


class MeshPart:
    """A user's mesh: regions by box, polygon or PLY label in the mesh frame, each on its best-fit plane.

    Args:
        scene: The cell scene built on the mesh (its rotation places the part in the world).
        path: The mesh file (for messages).
        regions: The episode's RegionSpecs.
        labels: Per-vertex label arrays by PLY property name.
    """

    uv_axes = ("u", "v")

    def __init__(self, scene: CellScene, path: str | Path, regions, labels: dict[str, np.ndarray]):
        self.mesh = scene.mesh_mm
        self.path = str(path)
        self.labels = labels
        self.vertices = np.asarray(self.mesh.vertices)
        self.edge_mm = 2.0 * float(np.median(self.mesh.edges_unique_length))
        """How close in v a surround vertex must lie to a region vertex [mm] (two median edges)."""
        self.frames, self.uvs = [], []
        loops = inner_loops(self.mesh)
        for r in regions:
            rv = self.select(r)
            frame = region_frame(self.mesh, rv)
            where = f"mesh file {self.path!r}, region {r.name!r}"
            check_region_mesh(self.mesh, rv, frame, where, loops)
            check_faces_tool(scene.rotation @ frame.normal, where)
            self.frames.append(frame)
            self.uvs.append(frame.uv(self.vertices))
        self.whole = region_frame(self.mesh, np.arange(len(self.vertices)))

    def select(self, r) -> np.ndarray:
        """The region's vertex indices; ConfigError naming the file and the mesh's extent if none."""
        if r.selector == "box":
            mask, given = in_mesh_box(self.vertices, r.box_mm), f"box_mm {[list(c) for c in r.box_mm]}"
        elif r.selector == "polygon":
            mask = in_polygon(self.vertices, r.polygon_mm, r.polygon_axis)
            given = f"polygon_mm (seen along {r.polygon_axis})"
        else:
            mask, given = self.labels[r.label_attribute] == r.label, f"{r.label_attribute} = {r.label}"
        rv = np.flatnonzero(mask)
        if rv.size == 0:
            lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
            span = f"({lo[0]:.0f}, {lo[1]:.0f}, {lo[2]:.0f}) to ({hi[0]:.0f}, {hi[1]:.0f}, {hi[2]:.0f}) mm"
            where = f"region.{r.name}: no vertex of mesh file {self.path!r} lies in {given}"
            raise ConfigError(f"{where}; the mesh spans {span}")
        return rv

    def uv(self, index: int) -> np.ndarray:
        """Surface coordinates of every vertex on region ``index``'s plane [mm], (V, 2)."""
        return self.uvs[index]

    def cross_direction(self, index: int) -> tuple[float, float, float]:
        """Normal of region ``index``'s raster planes: its plane's u axis."""
        return tuple(float(x) for x in self.frames[index].e_u)

    def surround(self, index: int, r, margin_mm: float) -> np.ndarray:
        """Vertices up to the margin across the lines from the region (never along them), facing its way, (V,)."""
        uv = self.uvs[index]
        near = along_lines_surround(uv[self.select(r)], uv, margin_mm, self.edge_mm)
        return near & (np.asarray(self.mesh.vertex_normals) @ self.frames[index].normal >= SURROUND_NORMAL_COS)

    def map_uv(self) -> np.ndarray:
        """The whole mesh projected on its best-fit plane, for the maps [mm], (V, 2)."""
        return self.whole.uv(self.vertices)

    def layout(self, regions, owner: np.ndarray) -> tuple[dict, list[str], list[str]]:
        """The recording's region layout: each vertex's region as planned, and the map's coordinates."""
        datasets = {REGION_KEY: np.asarray(owner, dtype=np.int32), UV_KEY: self.map_uv().astype(np.float32)}
        return datasets, [r.name for r in regions], list(self.uv_axes)


def episode_part(cfg) -> tuple[CellScene, CabinPart | MeshPart]:
    """Build the cell scene of an episode and its part (loading and checking a user mesh first).

    Args:
        cfg: The episode config (cell.episode_config.EpisodeConfig).

    Returns:
        (scene, part). Raises MeshError (file, region, fix) or ConfigError before any motion.
    """
    scene_cfg = replace(SceneConfig(), min_vertices=cfg.cabin_vertices, apex_m=tuple(cfg.cabin_apex_m))
    if cfg.mesh is None:
        scene = build_scene(scene_cfg)
        return scene, CabinPart(scene.mesh_mm)
    attributes = sorted({r.label_attribute for r in cfg.regions if r.selector == "label"})
    mesh = load_surface_mesh(cfg.mesh, cfg.mesh_units, attribute=tuple(attributes), units_key="episode.mesh_units")
    placed = replace(
        scene_cfg,
        rotation_deg=tuple(cfg.mesh_rotation_deg),
        position_m=None if cfg.mesh_position_m is None else tuple(cfg.mesh_position_m),
    )
    scene = build_scene(placed, mesh_mm=mesh)
    labels = {a: np.asarray(mesh.vertex_attributes[a]) for a in attributes}
    return scene, MeshPart(scene, cfg.mesh, cfg.regions, labels)


__all__ = ["AXIS", "CabinPart", "MeshPart", "episode_part", "in_box", "point_words", "span_words", "unrolled"]
