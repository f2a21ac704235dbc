"""The heatmap's display mesh: a large surface drawn decimated, each drawn vertex coloured by the worst below it."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from models.errors import ConfigError

DISPLAY_VERTICES = 200_000
"""Most vertices the heatmap draws; a larger surface is drawn decimated (vertex clustering)."""


class DisplayMesh:
    """The surface as the heatmap draws it, and the surface vertices each drawn vertex stands for.

    Up to ``max_vertices`` vertices the surface is drawn as it is. A larger one (a scanned
    part has 0.2-2 M) is decimated by vertex clustering: the vertices are binned in cubic
    cells and by the octant of their normal (so the two sheets of a thin wall, or the faces
    of a sharp edge, stay apart), each bin becomes one drawn vertex at its members' mean
    position, faces are mapped onto the bins and those that collapse, turn over or repeat
    are dropped.
    The cell grows from the size that would leave ``max_vertices`` bins on an even sheet (by
    the square root of the excess, at least 5 %) until at most ``max_vertices`` bins are
    left, so the browser's mesh and every push stay the size of a 200k-vertex surface
    whatever the part.

    Colours keep the full resolution where it matters (``deviation``): a drawn vertex shows
    the lowest residual - target of its members if any is over-ground (below 0), else the
    highest if any is above the band, else their mean, so a red or blue vertex of the surface
    is never averaged away, and green means that all it stands for is in band. Thickness
    read-outs (clicks, zone tables) use the surface itself.

    Args:
        vertices: Surface vertex positions, (V, 3).
        faces: Triangles, (F, 3), counter-clockwise seen from outside.
        max_vertices: Most vertices drawn.
    """

    def __init__(self, vertices, faces, max_vertices: int = DISPLAY_VERTICES) -> None:
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ConfigError(f"expected vertices (V, 3) and faces (F, 3); got {v.shape}, {f.shape}")
        if max_vertices < 3:
            raise ConfigError(f"max_vertices = {max_vertices} must be >= 3")
        self.n_surface = len(v)
        """Vertices of the surface."""
        self.decimated = len(v) > max_vertices
        """Whether the drawn mesh is a decimated copy of the surface."""
        if not self.decimated:
            self.vertices, self.faces = v, f
            self.cluster = np.arange(len(v))
            """Drawn vertex of each surface vertex, (V,)."""
            self.cell_size = 0.0
            """Edge of the clustering cells (0: not decimated) [units of ``vertices``]."""
        else:
            self.cluster, self.cell_size = _clusters(v, f, max_vertices)
            count = np.bincount(self.cluster)
            self.vertices = np.column_stack([np.bincount(self.cluster, v[:, a]) / count for a in range(3)])
            self.faces = _collapsed_faces(v, f, self.cluster, self.vertices)
        counts = np.bincount(self.cluster, minlength=len(self.vertices))
        self._members = np.argsort(self.cluster, kind="stable")
        self._starts = np.concatenate([[0], np.cumsum(counts)])
        self._counts = counts
        self._rows = max(1, min(int(counts.max()), int(np.ceil(2.0 * counts.mean()))))

    def members(self, ids: np.ndarray, target_mm: np.ndarray) -> TileMembers:
        """What the drawn vertices ``ids`` stand for, laid out for ``deviation``.

        Args:
            ids: Drawn vertices, (D,).
            target_mm: Target at every surface vertex [mm], (V,); NaN where uncoated.
        """
        ids = np.asarray(ids, dtype=np.int64)
        target = np.asarray(target_mm, dtype=float)
        starts, counts, rows = self._starts[ids], self._counts[ids], self._rows
        k = np.arange(rows)[:, None]
        valid = k < counts
        table = self._members[starts + np.where(valid, k, 0)]  # padding repeats each column's first member
        big = np.flatnonzero(counts > rows)
        offsets = np.concatenate([[0], np.cumsum(counts[big])[:-1]]).astype(np.int64)
        flat = np.repeat(starts[big] - offsets, counts[big]) + np.arange(int(counts[big].sum()))
        big_idx = self._members[flat]
        return TileMembers(table, np.where(valid, target[table], np.nan), big, big_idx, target[big_idx], offsets)

    def deviation(self, thickness_mm: np.ndarray, members: TileMembers, band_mm: float) -> np.ndarray:
        """Residual - target to draw at some drawn vertices, from the surface's own [mm].

        Args:
            thickness_mm: Thickness at every surface vertex [mm], (V,).
            members: ``members(ids, target_mm)`` of the drawn vertices.
            band_mm: Width of the tolerance band [mm].

        Returns:
            Per drawn vertex: the lowest member's value if one is below 0, else the highest
            if one is above ``band_mm``, else the members' mean; NaN where all are NaN.
        """
        table, target, big, big_idx, big_target, big_offsets = members
        d = thickness_mm[table] - target  # NaN at the padding and where uncoated
        if not self.decimated:
            return d[0]
        low, high = np.fmin.reduce(d, axis=0), np.fmax.reduce(d, axis=0)
        nan = np.isnan(d)
        np.copyto(d, 0.0, where=nan)
        total, n = d.sum(axis=0), len(d) - nan.sum(axis=0)
        if big.size:  # the few drawn vertices standing for more than the table's rows
            db = thickness_mm[big_idx] - big_target
            low[big], high[big] = np.fmin.reduceat(db, big_offsets), np.fmax.reduceat(db, big_offsets)
            nan = np.isnan(db)
            total[big] = np.add.reduceat(np.where(nan, 0.0, db), big_offsets)
            n[big] = np.add.reduceat((~nan).astype(np.int64), big_offsets)
        mean = np.divide(total, n, out=np.full(len(total), np.nan), where=n > 0)
        return np.where(low < 0.0, low, np.where(high > band_mm, high, mean))


class TileMembers(NamedTuple):
    """The surface vertices some drawn vertices stand for (``DisplayMesh.members``).

    Attributes:
        table: Surface vertex indices, (K, D): column j lists drawn vertex j's first K
            members, padded by repeating its first one (K: twice the mean members, at most).
        target_mm: The members' targets, NaN at the padding and where uncoated, (K, D).
        big: Columns whose drawn vertex has more than K members, (B,).
        big_members: All members of those, grouped column by column.
        big_target_mm: Their targets.
        big_offsets: Start of each group in ``big_members`` (``np.ufunc.reduceat`` offsets), (B,).
    """

    table: np.ndarray
    target_mm: np.ndarray
    big: np.ndarray
    big_members: np.ndarray
    big_target_mm: np.ndarray
    big_offsets: np.ndarray


def _clusters(v: np.ndarray, f: np.ndarray, max_vertices: int) -> tuple[np.ndarray, float]:
    """Cluster label of every vertex and the cell edge that keeps at most ``max_vertices`` clusters."""
    edge = v[f[:, 1]] - v[f[:, 0]]
    cell = max(float(np.sqrt((edge * edge).sum(axis=1)).mean()), 1e-12) * np.sqrt(len(v) / max_vertices)
    # vertex normals as the sum of the faces' area vectors around each vertex (only their octant counts)
    area = np.cross(edge, v[f[:, 2]] - v[f[:, 0]])
    normals = np.column_stack([np.bincount(f.ravel(), np.repeat(area[:, a], 3), len(v)) for a in range(3)])
    octant = (normals[:, 0] >= 0) * 4 + (normals[:, 1] >= 0) * 2 + (normals[:, 2] >= 0)
    origin = v.min(axis=0)
    while True:
        span = np.floor(np.ptp(v, axis=0) / cell).astype(np.int64) + 1
        if float(np.prod(span.astype(float))) * 8 >= 2.0**62:  # keys must fit in int64
            cell *= 2.0
            continue
        ijk = np.floor((v - origin) / cell).astype(np.int64)
        key = ((ijk[:, 0] * span[1] + ijk[:, 1]) * span[2] + ijk[:, 2]) * 8 + octant
        labels, cluster = np.unique(key, return_inverse=True)
        if len(labels) <= max_vertices:
            return cluster.reshape(-1), cell
        cell *= max(1.05, np.sqrt(len(labels) / max_vertices))  # bins fall as the cell's area grows


def _collapsed_faces(v: np.ndarray, f: np.ndarray, cluster: np.ndarray, drawn: np.ndarray) -> np.ndarray:
    """The surface's faces on the clusters: those that collapse, turn over or repeat another are dropped.

    Args:
        v: Surface vertices, (V, 3).
        f: Surface faces, (F, 3).
        cluster: Cluster of each surface vertex, (V,).
        drawn: Cluster positions, (D, 3).
    """
    fc = cluster[f]
    keep = (fc[:, 0] != fc[:, 1]) & (fc[:, 1] != fc[:, 2]) & (fc[:, 0] != fc[:, 2])
    f, fc = f[keep], fc[keep]
    before = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    after = np.cross(drawn[fc[:, 1]] - drawn[fc[:, 0]], drawn[fc[:, 2]] - drawn[fc[:, 0]])
    fc = fc[np.einsum("ij,ij->i", before, after) > 0.0]  # a sliver or a face turned over by the clustering
    n = len(drawn)
    s = np.sort(fc, axis=1)
    _, first = np.unique((s[:, 0] * n + s[:, 1]) * n + s[:, 2], return_index=True)
    return fc[np.sort(first)]
