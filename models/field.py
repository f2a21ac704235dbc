"""Per-vertex coating-thickness field on a surface mesh, updated stroke by stroke."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from models.errors import ConfigError
from models.removal import StrokeTable
from models.surface import VertexIndex, vertex_areas

SHAPE_POINTS = 512
"""Most neighbours a curvature estimate takes (``ThicknessField.shape_operator``); meshes up to
about 200k vertices on a cabin section have fewer within its window."""


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (np.cross's value without its broadcasting machinery)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _stroke_frame(start_mm, end_mm, normal):
    """Start point, unit normal, unit feed direction (end - start in the tangent plane), length [mm]."""
    p0 = np.asarray(start_mm, dtype=float)
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    d = np.asarray(end_mm, dtype=float) - p0
    d = d - n * (d @ n)
    length = float(np.linalg.norm(d))
    return p0, n, (d / length if length >= 1e-9 else d), length


@dataclass(frozen=True)
class SubstrateEvent:
    """Vertices ground through to the substrate by one stroke.

    Attributes:
        vertices: Indices of the vertices whose thickness was clamped at 0.
        lost_depth_mm: Depth the stroke would have removed below the substrate [mm].
    """

    vertices: np.ndarray
    lost_depth_mm: float


@dataclass
class ThicknessField:
    """Coating thickness at every vertex of a surface, with a zone label per vertex.

    Attributes:
        vertices_mm: Vertex positions [mm], shape (V, 3).
        normals: Unit outward normals, shape (V, 3).
        thickness_mm: Coating thickness [mm], shape (V,), >= 0 (0 is the substrate).
        zone: Zone label per vertex (-1: not coated / no zone), shape (V,).
        areas_mm2: Surface area each vertex represents [mm^2], shape (V,).
        events: Substrate events recorded by strokes, in order.
    """

    vertices_mm: np.ndarray
    normals: np.ndarray
    thickness_mm: np.ndarray
    zone: np.ndarray
    areas_mm2: np.ndarray
    events: list[SubstrateEvent] = field(default_factory=list)
    index_cell_mm: float = 4.0
    _shape: dict[int, np.ndarray] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.array(self.vertices_mm, dtype=float)
        n = len(v)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ConfigError(f"vertices_mm has shape {v.shape}; expected (V, 3)")
        self.vertices_mm = v
        self.normals = self._checked("normals", self.normals, (n, 3))
        self.normals = self.normals / np.linalg.norm(self.normals, axis=1, keepdims=True)
        self.thickness_mm = self._checked("thickness_mm", self.thickness_mm, (n,))
        if np.any(self.thickness_mm < 0) or not np.all(np.isfinite(self.thickness_mm)):
            raise ConfigError("thickness_mm must be finite and >= 0 at every vertex")
        self.zone = np.array(self.zone, dtype=np.int64).reshape(n)
        self.areas_mm2 = self._checked("areas_mm2", self.areas_mm2, (n,))
        self.index = VertexIndex(v, self.index_cell_mm)

    @staticmethod
    def _checked(name: str, value, shape: tuple) -> np.ndarray:
        a = np.array(value, dtype=float)
        if a.shape != shape:
            raise ConfigError(f"{name} has shape {a.shape}; expected {shape}")
        return a

    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, thickness_mm, zone=None, **kw) -> ThicknessField:
        """Field on ``mesh`` (vertices in mm) with the given per-vertex thickness and zones."""
        n = len(mesh.vertices)
        t = np.broadcast_to(np.asarray(thickness_mm, dtype=float), (n,))
        z = np.zeros(n, dtype=np.int64) if zone is None else zone
        return cls(mesh.vertices, mesh.vertex_normals, t, z, vertex_areas(mesh), **kw)

    def apply_stroke(
        self,
        table: StrokeTable,
        start_mm,
        end_mm,
        normal,
        normal_tolerance_mm: float = 3.0,
    ) -> float:
        """Remove what the footprint of ``table`` takes off while its TCP goes start -> end.

        Only vertices in buckets around the swept box are visited. The stroke frame is
        u along (end - start) projected on the tangent plane of ``normal``, w = normal x u.

        Args:
            table: Stroke table of the footprint at this stroke's force, speeds and coefficient.
            start_mm: TCP position at the stroke's start [mm], shape (3,).
            end_mm: TCP position at its end [mm], shape (3,).
            normal: Surface normal at the stroke (unit, outward), shape (3,).
            normal_tolerance_mm: Vertices farther than this from the tangent plane are skipped
                (the far side of a thin part) [mm].

        Returns:
            Removed volume [mm^3].
        """
        idx, depth = self.stroke_depth(table, start_mm, end_mm, normal, normal_tolerance_mm)
        return self._remove(idx, depth) if idx.size else 0.0

    def stroke_depth(
        self, table: StrokeTable, start_mm, end_mm, normal, normal_tolerance_mm: float = 3.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """What ``apply_stroke`` would remove, without removing it: vertex indices and depths [mm].

        Args:
            table: Stroke table of the footprint.
            start_mm: TCP position at the stroke's start [mm], shape (3,).
            end_mm: TCP position at its end [mm], shape (3,).
            normal: Surface normal at the stroke (unit, outward), shape (3,).
            normal_tolerance_mm: As in apply_stroke [mm].

        Returns:
            (indices, depths): the vertices the footprint reaches and their depths [mm].
        """
        p0, n, eu, length = _stroke_frame(start_mm, end_mm, normal)
        if length < 1e-9:
            return np.empty(0, dtype=np.intp), np.empty(0)
        idx, u, w = self._candidates(p0, eu, _cross(n, eu), n, table, length, normal_tolerance_mm)
        if idx.size == 0:
            return idx, np.empty(0)
        return idx, table.stroke_depth(u, w, length)

    def _candidates(self, p0, eu, ew, n, table, length, tol):
        u_lo, u_hi = table.u_edges_mm[0], table.u_edges_mm[-1] + length
        w_lo, w_hi = table.w_mm[0], table.w_mm[-1]
        # the swept box p0 + a eu + b ew + c n over its corners, axis by axis: each term at its extreme
        basis = np.stack([eu, ew, n])
        ends = np.array([[u_lo, u_hi], [w_lo, w_hi], [-tol, tol]])[:, :, None] * basis[:, None, :]
        cand = self.index.query_box(p0 + ends.min(axis=1).sum(axis=0), p0 + ends.max(axis=1).sum(axis=0))
        rel = self.vertices_mm[cand] - p0
        uwh = np.empty((3, cand.size))
        for row, axis in zip(uwh, (eu, ew, n)):
            np.matmul(rel, axis, out=row)
        keep = ((uwh >= np.array([[u_lo], [w_lo], [-tol]])) & (uwh <= np.array([[u_hi], [w_hi], [tol]]))).all(axis=0)
        keep &= self.normals[cand] @ n > 0.5
        return cand[keep], uwh[0, keep], uwh[1, keep]

    def _remove(self, idx: np.ndarray, depth: np.ndarray) -> float:
        t = self.thickness_mm[idx]
        taken = np.minimum(depth, t)
        through = depth > t
        if (through & (depth > 0)).any():
            self.events.append(SubstrateEvent(idx[through].copy(), float((depth - taken).max())))
        self.thickness_mm[idx] = t - taken
        return float(taken @ self.areas_mm2[idx])

    def line(self, start_mm, end_mm, normal, table: StrokeTable, normal_tolerance_mm: float = 3.0) -> StrokeLine:
        """Cache the vertices a footprint like ``table``'s can touch along one straight line.

        Args:
            start_mm: Line start (TCP) [mm], shape (3,).
            end_mm: Line end [mm], shape (3,).
            normal: Surface normal along the line, shape (3,).
            table: Any stroke table of the footprint (only its extent is used).
            normal_tolerance_mm: As in apply_stroke [mm].

        Returns:
            A StrokeLine that applies strokes between arc lengths of this line.
        """
        p0, n, eu, length = _stroke_frame(start_mm, end_mm, normal)
        if length < 1e-9:
            raise ConfigError("a stroke line needs distinct start and end points")
        idx, u, w = self._candidates(p0, eu, np.cross(n, eu), n, table, length, normal_tolerance_mm)
        order = np.argsort(u, kind="stable")
        return StrokeLine(self, idx[order], u[order], w[order], length)

    def shape_operator(self, vertex: int, normal: np.ndarray) -> np.ndarray:
        """Shape operator dn/dp of the surface at a vertex, from its neighbours' normals, (3, 3) [1/mm].

        Least squares over the vertices within 8 mm (a box of the bucket index):
        (n_j - n_i) = S (p_j - p_i), both projected on the tangent plane of ``normal``,
        symmetrised; positive curvature is convex (normals diverge). On a dense mesh the
        window's vertices are thinned evenly (every k-th in bucket order) to at most
        ``SHAPE_POINTS``, so the estimate costs the same on any mesh; the curvature of a
        smooth surface over an 8 mm window needs no more. Cached per vertex on the field, so
        every pass over the surface shares it.

        Args:
            vertex: Vertex index.
            normal: Unit normal of the tangent plane there (the vertex normal), (3,).
        """
        s = self._shape.get(vertex)
        if s is None:
            p0 = self.vertices_mm[vertex]
            idx = self.index.query_box(p0 - 8.0, p0 + 8.0)
            if idx.size > SHAPE_POINTS:
                idx = idx[:: -(-idx.size // SHAPE_POINTS)]
            dp = self.vertices_mm[idx] - p0
            dn = self.normals[idx] - self.normals[vertex]
            proj = np.eye(3) - np.outer(normal, normal)
            dp, dn = dp @ proj, dn @ proj
            sol, *_ = np.linalg.lstsq(dp, dn, rcond=None)
            s = 0.5 * (sol + sol.T)
            self._shape[vertex] = s
        return s

    def zone_vertices(self, zone: int) -> np.ndarray:
        """Indices of the vertices of one zone."""
        return np.flatnonzero(self.zone == zone)


class StrokeLine:
    """The vertices along one straight line, sorted by arc length, for repeated small strokes.

    Stepping along a known raster line, each update only slices the sorted candidates and
    evaluates the table in u; the projection, the bucket query and the interpolation across
    the feed are done once per line (and per table shape).
    """

    def __init__(self, field: ThicknessField, idx: np.ndarray, u: np.ndarray, w: np.ndarray, length: float):
        self.field, self.idx, self.u, self.w, self.length = field, idx, u, w, length
        self._weights_key: tuple | None = None

    def _weights(self, table: StrokeTable):
        key = (table.w_mm[0], table.w_mm[-1], table.w_mm.size)
        if key != self._weights_key:
            iw, tw, inside = table.column_weights(self.w)
            self._iw, self._tw, self._inside = iw, tw, inside
            self._weights_key = key
        return self._iw, self._tw, self._inside

    def advance(self, table: StrokeTable, s0_mm: float, s1_mm: float) -> float:
        """Apply the stroke of ``table`` from arc length s0 to s1 along the line [mm].

        Returns:
            Removed volume [mm^3].
        """
        if s1_mm <= s0_mm:
            return 0.0
        iw, tw, inside = self._weights(table)
        lo = np.searchsorted(self.u, s0_mm + table.u_edges_mm[0], side="left")
        hi = np.searchsorted(self.u, s1_mm + table.u_edges_mm[-1], side="right")
        sl = slice(lo, hi)
        rel = self.u[sl] - s0_mm
        iw, tw = iw[sl], tw[sl]
        depth = table.cumulative_at(rel, iw, tw) - table.cumulative_at(rel - (s1_mm - s0_mm), iw, tw)
        depth *= inside[sl]
        return self.field._remove(self.idx[sl], depth)
