"""Surface meshes for the thickness field: a flat test plate and a bucket index over vertices."""

from __future__ import annotations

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

    def _key(self, ijk: np.ndarray) -> np.ndarray:
        ny, nz = self.shape[1], self.shape[2]
        return (ijk[..., 0] * ny + ijk[..., 1]) * nz + ijk[..., 2]

    def query_box(self, lo_mm: np.ndarray, hi_mm: np.ndarray) -> np.ndarray:
        """Indices of vertices in buckets overlapping the box [lo, hi] (a superset), int array."""
        lo = np.clip(np.floor((np.asarray(lo_mm) - self.origin) / self.cell).astype(np.int64), 0, self.shape - 1)
        hi = np.clip(np.floor((np.asarray(hi_mm) - self.origin) / self.cell).astype(np.int64), 0, self.shape - 1)
        if np.any(np.asarray(hi_mm) < self.origin) or np.any(lo > hi):
            return np.empty(0, dtype=np.intp)
        ix, iy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
        ny, nz = self.shape[1], self.shape[2]
        col = (ix.ravel() * ny + iy.ravel()) * nz
        starts = np.searchsorted(self.sorted_keys, col + lo[2], side="left")
        ends = np.searchsorted(self.sorted_keys, col + hi[2], side="right")
        counts = ends - starts
        total = int(counts.sum())
        if total == 0:
            return np.empty(0, dtype=np.intp)
        # ranges -> flat indices: position within the concatenation minus the range offset
        offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
        return self.order[np.arange(total) + offsets]
