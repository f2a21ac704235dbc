"""Cabin-section surfaces: parametric cylinder or cone-frustum shells, and validated user meshes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh

from models.errors import MeshError, check_range

MESH_SUFFIXES = (".obj", ".ply", ".stl")
"""File types load_surface_mesh reads."""
SIZE_RANGE_MM = (50.0, 10_000.0)
"""Plausible largest bounding-box extent of a cabin surface [mm]."""
SIZE_RANGE_M = (0.05, 10.0)
"""The same range in metres, used to recognise a mesh saved in metres [m]."""
MAX_EDGE_MM = 10.0
"""Coarsest median edge length accepted: the 50 mm disc's footprint needs finer sampling [mm]."""


def cabin_mesh(
    radius_mm: float = 1000.0,
    length_mm: float = 400.0,
    arc_deg: float = 30.0,
    end_radius_mm: float | None = None,
    min_vertices: int = 50_000,
) -> trimesh.Trimesh:
    """Build the coated exterior surface of a cabin section as a triangle mesh in millimetres.

    The section's axis is the x axis, x in [-L/2, L/2]; the surface lies at radius
    r(x) = R0 + (R1 - R0) (x / L + 1/2) from it (R1 = R0 for a cylinder, otherwise a cone
    frustum), over the polar angle phi in [-arc/2, arc/2] measured from +z, so the arc's apex
    at mid-length is the point (0, 0, r(0)). A vertex is (x, r sin phi, r cos phi); the grid
    spacing is close to equal along and across the axis. Face normals point outward, away
    from the axis: the coated side, where the tool works.

    Args:
        radius_mm: Radius R0 at x = -L/2 [mm], 100-5000.
        length_mm: Length L along the axis [mm], 20-5000.
        arc_deg: Angular extent of the section [deg], 1-360 (360 is a closed ring seam-open).
        end_radius_mm: Radius R1 at x = +L/2 [mm] for a cone frustum; None for a cylinder.
        min_vertices: Fewest vertices the grid may have, at least 4.

    Returns:
        The surface mesh, unprocessed (vertex order is the grid, row-major along phi).
    """
    r0 = check_range("radius_mm", radius_mm, 100.0, 5000.0, "mm")
    r1 = r0 if end_radius_mm is None else check_range("end_radius_mm", end_radius_mm, 100.0, 5000.0, "mm")
    length = check_range("length_mm", length_mm, 20.0, 5000.0, "mm")
    arc = math.radians(check_range("arc_deg", arc_deg, 1.0, 360.0, "deg"))
    n_min = int(check_range("min_vertices", min_vertices, 4, 5e7))
    arc_len = 0.5 * (r0 + r1) * arc
    n_len = max(2, math.ceil(math.sqrt(n_min * length / arc_len)))
    n_arc = max(2, math.ceil(n_min / n_len))
    x = np.linspace(-0.5 * length, 0.5 * length, n_len)
    phi = np.linspace(-0.5 * arc, 0.5 * arc, n_arc)
    r = r0 + (r1 - r0) * (x / length + 0.5)
    xx = np.repeat(x, n_arc)
    rr = np.repeat(r, n_arc)
    pp = np.tile(phi, n_len)
    vertices = np.column_stack([xx, rr * np.sin(pp), rr * np.cos(pp)])
    idx = np.arange(n_len * n_arc).reshape(n_len, n_arc)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    # (a, b, c): x grows along a->c and phi along a->b; (c - a) x (b - a) points outward.
    faces = np.concatenate([np.column_stack([a, c, b]), np.column_stack([b, c, d])])
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def load_surface_mesh(
    path: str | Path,
    units: str = "auto",
    max_degenerate_fraction: float = 0.01,
    attribute: tuple[str, ...] = (),
    units_key: str = "units",
) -> trimesh.Trimesh:
    """Load a user's coated-surface mesh (STL, OBJ or PLY) and return it validated, in mm.

    Checks, each with a MeshError naming what was expected and what arrived: the file type;
    that it reads as one triangle mesh with finite vertices (coincident vertices are merged,
    as STL repeats them per face); the units (``"auto"`` takes a
    largest extent of 50-10000 as millimetres and 0.05-10 as metres, scaled by 1000); that
    degenerate (zero-area) faces are at most ``max_degenerate_fraction`` of all faces (those
    are dropped); that no edge is shared by more than two faces (non-manifold: the surface
    would not be one sheet); that the winding is consistent so normals are defined (repaired
    when trimesh can); and that the median edge is at most MAX_EDGE_MM. The coated side is
    the side the face normals point to. A size that fits the other unit (units off by 1000)
    is named as such, with the setting that fixes it.

    Args:
        path: Mesh file.
        units: ``"auto"``, ``"mm"`` or ``"m"``.
        max_degenerate_fraction: Largest share of degenerate faces tolerated, 0-1.
        attribute: Names of per-vertex PLY properties to keep (e.g. a region label); each is
            carried through the cleaning as ``mesh.vertex_attributes[name]``.
        units_key: Name of the units setting in messages (``mesh_units`` in an episode file).

    Returns:
        The cleaned mesh in millimetres.
    """
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise MeshError(f"mesh file {str(path)!r} has type {path.suffix!r}; known: .obj, .ply, .stl")
    if units not in ("auto", "m", "mm"):
        raise MeshError(f"units = {units!r}; known: auto, m, mm")
    frac = check_range("max_degenerate_fraction", max_degenerate_fraction, 0.0, 1.0)
    if not path.is_file():
        raise MeshError(f"mesh file {str(path)!r} does not exist")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types on bad files
        raise MeshError(f"mesh file {str(path)!r} could not be read: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"mesh file {str(path)!r} holds no triangle faces")
    vertices = np.asarray(mesh.vertices, dtype=float)
    if not np.all(np.isfinite(vertices)):
        raise MeshError(f"mesh file {str(path)!r} has non-finite vertex coordinates")
    extra = {name: _vertex_attribute(mesh, name, path) for name in attribute}
    vertices = vertices * _unit_scale(float(np.ptp(vertices, axis=0).max()), units, path, units_key)
    mesh = trimesh.Trimesh(vertices=vertices, faces=np.asarray(mesh.faces), process=False, vertex_attributes=extra)
    mesh.merge_vertices()  # STL stores three vertices per face; the field needs shared ones
    mesh = _drop_degenerate(mesh, frac, path)
    _check_manifold(mesh, path)
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        if not mesh.is_winding_consistent:
            raise MeshError(
                f"mesh file {str(path)!r} has inconsistent face winding that cannot be repaired "
                "(non-manifold edges?); normals would be undefined"
            )
    edge = float(np.median(mesh.edges_unique_length))
    if edge > MAX_EDGE_MM:
        raise MeshError(
            f"mesh file {str(path)!r} is too coarse: median edge {edge:.3g} mm; expected <= "
            f"{MAX_EDGE_MM:g} mm (subdivide it)"
        )
    return mesh


def _unit_scale(extent: float, units: str, path: Path, key: str = "units") -> float:
    """Return the factor to millimetres for a mesh whose largest extent is ``extent``."""
    lo_mm, hi_mm = SIZE_RANGE_MM
    lo_m, hi_m = SIZE_RANGE_M
    if units == "mm" or (units == "auto" and lo_mm <= extent <= hi_mm):
        scale = 1.0
    elif units == "m" or (units == "auto" and lo_m <= extent <= hi_m):
        scale = 1000.0
    else:
        raise MeshError(
            f"mesh file {str(path)!r} has largest extent {extent:.6g}, which fits neither "
            f"millimetres [{lo_mm:g}, {hi_mm:g}] nor metres [{lo_m:g}, {hi_m:g}]; pass {key}='mm' "
            f"or {key}='m'"
        )
    if not lo_mm <= extent * scale <= hi_mm:
        other = "m" if scale == 1.0 else "mm"
        fits = lo_mm <= extent * 1000.0 / scale <= hi_mm
        unit_name = {"m": "metres", "mm": "millimetres"}[other]
        hint = f"; its size fits {unit_name}: the units are off by 1000, set {key} = {other!r}" if fits else ""
        raise MeshError(
            f"mesh file {str(path)!r} is {extent * scale:.6g} mm across in units={units!r}; "
            f"allowed [{lo_mm:g}, {hi_mm:g}] mm{hint}"
        )
    return scale


def _vertex_attribute(mesh: trimesh.Trimesh, name: str, path: Path) -> np.ndarray:
    """A per-vertex property of the file as read (PLY, ASCII or binary), shape (V,)."""
    raw = mesh.metadata.get("_ply_raw", {}).get("vertex", {}).get("data", {})
    fields = list(raw.dtype.names or ()) if isinstance(raw, np.ndarray) else list(raw)  # binary: structured array
    values = raw[name] if name in fields else mesh.vertex_attributes.get(name)
    if values is None:
        have = sorted(k for k in fields if k not in ("x", "y", "z"))
        kind = "a PLY file" if path.suffix.lower() == ".ply" else f"a {path.suffix} file (labels need a PLY file)"
        raise MeshError(
            f"mesh file {str(path)!r} ({kind}) has no per-vertex property {name!r}; "
            f"its vertex properties: {', '.join(have) or 'none'}"
        )
    return np.asarray(values).reshape(len(mesh.vertices), -1)[:, 0]


def _check_manifold(mesh: trimesh.Trimesh, path: Path) -> None:
    """Refuse edges shared by more than two faces: a surface to grind is one sheet."""
    edges = np.sort(mesh.edges, axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    bad = counts > 2
    if bad.any():
        at = mesh.vertices[unique[np.flatnonzero(bad)[0]]].mean(axis=0)
        raise MeshError(
            f"mesh file {str(path)!r} is non-manifold: {int(bad.sum())} edges are shared by more than "
            f"two faces (the first at ({at[0]:.1f}, {at[1]:.1f}, {at[2]:.1f}) mm); the coated surface must "
            "be one sheet: remove duplicate and internal faces (e.g. MeshLab's Repair Non Manifold Edges) "
            "and export it again"
        )


def _drop_degenerate(mesh: trimesh.Trimesh, frac: float, path: Path) -> trimesh.Trimesh:
    """Remove zero-area faces, refusing a mesh where more than ``frac`` of them are degenerate."""
    scale = float(np.ptp(mesh.vertices, axis=0).max())
    bad = mesh.area_faces <= 1e-12 * scale**2
    share = float(bad.mean())
    if share > frac:
        raise MeshError(
            f"mesh file {str(path)!r} has {int(bad.sum())} degenerate faces of {len(bad)} "
            f"({share:.1%}); allowed at most {frac:.1%}"
        )
    if bad.any():
        mesh.update_faces(~bad)
        mesh.remove_unreferenced_vertices()
    return mesh
