"""Surface meshes for the thickness field: a flat test plate and a bucket index over vertices."""

from __future__ import annotations

import math

import numpy as np
import trimesh


def plate_mesh(size_x_mm: float, size_y_mm: float, spacing_mm: float) -> trimesh.Trimesh:
    """A flat rectangular plate in z = 0, normal +z, on a regular vertex grid.

    Args:
        size_x_mm: Plate extent along x [mm], starting at 0.
        size_y_mm: Plate extent along y [mm], starting at 0.
        spacing_mm: Vertex spacing [mm].

    Returns:
        The plate as a triangle mesh (two triangles per grid cell).
    """
    nx = round(size_x_mm / spacing_mm) + 1
    ny = round(size_y_mm / spacing_mm) + 1
    x, y = np.meshgrid(np.linspace(0, size_x_mm, nx), np.linspace(0, size_y_mm, ny), indexing="ij")
    verts = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    a = (i * ny + j).ravel()
    faces = np.concatenate([np.column_stack([a, a + ny, a + ny + 1]), np.column_stack([a, a + ny + 1, a + 1])])
    return trimesh.Trimesh(verts, faces, process=False)


def vertex_areas(mesh: trimesh.Trimesh) -> np.ndarray:
    """Area each vertex represents: a third of its incident faces' areas [mm^2], shape (V,)."""
    areas = np.zeros(len(mesh.vertices))
    np.add.at(areas, mesh.faces.ravel(), np.repeat(mesh.area_faces / 3.0, 3))
    return areas


class VertexIndex:
    """Uniform bucket grid over vertices, sorted so that each bucket column is one slice.

    A query for an axis-aligned box returns candidate vertex indices without a Python loop
    over vertices or buckets: bucket columns (x, y) become ranges of the sorted key array.
    """

    def __init__(self, vertices_mm: np.ndarray, cell_mm: float) -> None:
        """Index ``vertices_mm`` (V, 3) [mm] with cubic buckets of edge ``cell_mm`` [mm]."""
        v = np.asarray(vertices_mm, dtype=float)
        self.cell = float(cell_mm)
        self.origin = v.min(axis=0) - 1e-9
        self.shape = np.floor((v.max(axis=0) - self.origin) / self.cell).astype(np.int64) + 1
        keys = self._key(np.floor((v - self.origin) / self.cell).astype(np.int64))
        self.order = np.argsort(keys, kind="stable")
        self.sorted_keys = keys[self.order]
        self._top = (self.shape - 1).tolist()
        self._ny, self._nz = int(self.shape[1]), int(self.shape[2])

    def _key(self, ijk: np.ndarray) -> np.ndarray:
        ny, nz = self.shape[1], self.shape[2]
        return (ijk[..., 0] * ny + ijk[..., 1]) * nz + ijk[..., 2]

    def query_box(self, lo_mm: np.ndarray, hi_mm: np.ndarray) -> np.ndarray:
        """Indices of vertices in buckets overlapping the box [lo, hi] (a superset), int array.

        The cost is that of the buckets the box covers (a search in the sorted keys per
        bucket column, then the vertices found), not of the mesh.
        """
        lo_f = ((np.asarray(lo_mm, dtype=float) - self.origin) / self.cell).tolist()
        hi_f = ((np.asarray(hi_mm, dtype=float) - self.origin) / self.cell).tolist()
        top = self._top
        if not math.isfinite(sum(lo_f) + sum(hi_f)):
            return np.empty(0, dtype=np.intp)
        if min(hi_f) < 0.0:  # the box ends below the grid's origin on some axis
            return np.empty(0, dtype=np.intp)
        lo = [max(math.floor(x), 0) for x in lo_f]
        if lo[0] > top[0] or lo[1] > top[1] or lo[2] > top[2]:  # the box starts beyond the grid
            return np.empty(0, dtype=np.intp)
        hi = [min(math.floor(x), t) for x, t in zip(hi_f, top)]
        if lo[0] > hi[0] or lo[1] > hi[1] or lo[2] > hi[2]:
            return np.empty(0, dtype=np.intp)
        ny, nz = self._ny, self._nz
        col = ((np.arange(lo[0], hi[0] + 1) * ny)[:, None] + np.arange(lo[1], hi[1] + 1)).ravel() * nz
        starts = self.sorted_keys.searchsorted(col + lo[2], side="left")
        ends = self.sorted_keys.searchsorted(col + hi[2], side="right")
        counts = ends - starts
        total = int(counts.sum())
        if total == 0:
            return np.empty(0, dtype=np.intp)
        # ranges -> flat indices: position within the concatenation minus the range offset
        offsets = np.repeat(starts - (np.cumsum(counts) - counts), counts)
        offsets += np.arange(total)
        return self.order[offsets]
