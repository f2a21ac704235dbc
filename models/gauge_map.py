"""The gauge map of a region: measurement points on a grid, and their readings interpolated over it.

The cell gauges each coated region on a regular grid (20 mm by default, paper section 4.2) in
the region's surface coordinates (u across the raster lines, v along them), from one edge to
the other (or an inset from them, ``episode.gauge_edge_inset_mm``). Between the points
the thickness is estimated by interpolating the readings:
  * ``"rbf"`` (default): a thin-plate spline with a linear trend (scipy RBFInterpolator),
    the smoothest interpolant of scattered data; it reproduces long-wavelength build
    differences to a few um on a 20 mm grid and extrapolates to the region's edges;
  * ``"linear"``: piecewise linear on the Delaunay triangulation, nearest reading outside it;
  * ``"nearest"``: the nearest reading (what a zone-mean controller implicitly assumes).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.interpolate import LinearNDInterpolator, RBFInterpolator
from scipy.spatial import cKDTree

from models.errors import ConfigError, check_range

INTERPOLATIONS = ("rbf", "linear", "nearest")
"""Ways of interpolating the gauge readings over a region."""


def grid_points(uv_mm: np.ndarray, grid_mm: float, inset_mm: float = 0.0) -> np.ndarray:
    """Indices of the region points nearest the nodes of a grid at most ``grid_mm`` apart.

    Along u and v the nodes run from ``inset_mm`` inside one edge (0: on it) to as far inside
    the other, at equal steps of at most ``grid_mm``: the map is read at the region's edges
    (where the raster's coverage is hardest to keep even, and where removal that differs from
    the plan would otherwise accumulate unseen) instead of being extrapolated there. A node
    counts when a region point lies within a quarter of the grid spacing of it, so irregular
    regions keep only the nodes that fall on them.

    Args:
        uv_mm: Region points in surface coordinates [mm], (M, 2).
        grid_mm: Largest spacing of the gauge points [mm].
        inset_mm: Distance of the outer nodes from the region's edge [mm].

    Returns:
        Sorted unique indices into ``uv_mm`` of the gauge points, (G,).
    """
    check_range("gauge.grid_mm", grid_mm, 1.0, 500.0, "mm")
    check_range("gauge.edge_inset_mm", inset_mm, 0.0, 500.0, "mm")
    uv = np.asarray(uv_mm, dtype=float)
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    axes = []
    for a in range(2):
        inset = min(inset_mm, 0.5 * (hi[a] - lo[a]))
        span = hi[a] - lo[a] - 2.0 * inset
        n = int(np.ceil(span / grid_mm - 1e-9)) + 1
        axes.append(np.linspace(lo[a] + inset, hi[a] - inset, n) if n > 1 else np.array([0.5 * (lo[a] + hi[a])]))
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    dist, idx = cKDTree(uv).query(nodes)
    keep = dist <= 0.25 * grid_mm
    if not np.any(keep):
        raise ConfigError(f"no region point lies near a node of the {grid_mm:g} mm gauge grid")
    return np.unique(idx[keep])


def planning_points(uv_mm: np.ndarray, areas_mm2: np.ndarray, cell_mm: float, keep: np.ndarray):
    """A region's points thinned to at most one per ``cell_mm`` square, the ``keep`` points all kept.

    The map, the feed schedule and the ripple filter work on a region's points; their cost
    grows with the points (the ripple filter's with their square per area), while what they
    resolve is set by the footprint and the line spacing (millimetres). On a mesh coarser than
    the cell nothing is dropped: two points in one square lie at most ``sqrt(2) cell_mm`` apart.
    On a dense scan each square keeps the point nearest its centre, and every dropped point's
    area goes to the nearest kept one, so the area weights still sum to the region's area.

    Args:
        uv_mm: Region points in surface coordinates [mm], (M, 2).
        areas_mm2: Area each point represents [mm^2], (M,).
        cell_mm: Side of the squares [mm].
        keep: Indices into ``uv_mm`` that must stay (the gauge points).

    Returns:
        Sorted indices of the kept points into ``uv_mm`` (P,), and the area each represents
        [mm^2] (P,).
    """
    check_range("planning cell_mm", cell_mm, 1e-3, 100.0, "mm")
    uv = np.asarray(uv_mm, dtype=float)
    cell = np.floor((uv - uv.min(axis=0)) / cell_mm).astype(np.int64)
    key = cell[:, 0] * (int(cell[:, 1].max()) + 1) + cell[:, 1]
    off = np.linalg.norm(uv - (uv.min(axis=0) + (cell + 0.5) * cell_mm), axis=1)
    order = np.lexsort((off, key))  # by square, nearest to its centre first
    first = order[np.r_[True, key[order][1:] != key[order][:-1]]]
    kept = np.union1d(first, np.asarray(keep, dtype=np.intp))
    if len(kept) == len(uv):
        return kept, np.asarray(areas_mm2, dtype=float).copy()
    owner = cKDTree(uv[kept]).query(uv)[1]
    return kept, np.bincount(owner, weights=np.asarray(areas_mm2, dtype=float), minlength=len(kept))


def interpolate(uv_points: np.ndarray, values: np.ndarray, uv_query: np.ndarray, method: str = "rbf") -> np.ndarray:
    """Gauge readings at points, interpolated at query points.

    Args:
        uv_points: Gauge point coordinates [mm], (G, 2).
        values: Readings [mm], (G,).
        uv_query: Where the map is wanted [mm], (M, 2).
        method: One of INTERPOLATIONS.

    Returns:
        Interpolated values [mm], (M,).
    """
    if method not in INTERPOLATIONS:
        raise ConfigError(f"gauge interpolation {method!r}; allowed: {', '.join(INTERPOLATIONS)}")
    p = np.asarray(uv_points, dtype=float)
    y = np.asarray(values, dtype=float)
    q = np.asarray(uv_query, dtype=float)
    nearest = y[cKDTree(p).query(q)[1]]
    spread = np.linalg.svd(p - p.mean(axis=0), compute_uv=False) if len(p) > 1 else np.zeros(1)
    if method == "nearest" or len(p) < 4 or spread[-1] < 1e-6 * max(spread[0], 1e-12):
        return nearest  # too few or collinear points: no surface through them
    if method == "linear":
        out = LinearNDInterpolator(p, y)(q)
        return np.where(np.isfinite(out), out, nearest)
    return RBFInterpolator(p, y, kernel="thin_plate_spline", degree=1)(q)


def smoothing_operator(uv_mm: np.ndarray, sigma_mm: float) -> sparse.csr_matrix:
    """Gaussian local-linear smoothing over scattered surface points, as a sparse matrix.

    ``(S f)_i`` is the value at point i of the plane fitted to f by weighted least squares with
    weights exp(-d^2 / 2 sigma^2) over the points within 3 sigma (local-linear regression: unlike
    a plain weighted mean it has no bias at a region's edges and corners, where the
    neighbourhood is one-sided, for fields that vary linearly). ``f - S f`` keeps what varies on
    scales of the order of sigma and below: with sigma a little over half a raster line
    spacing, the ripple the lines leave (period one and two spacings), which a 20 mm gauge grid
    cannot see.

    Args:
        uv_mm: Points [mm], (M, 2).
        sigma_mm: Kernel width [mm].

    Returns:
        (M, M) sparse matrix; S reproduces constant and linear fields exactly.
    """
    check_range("smoothing sigma_mm", sigma_mm, 1e-3, 1e3, "mm")
    uv = np.asarray(uv_mm, dtype=float)
    tree = cKDTree(uv)
    neighbours = tree.query_ball_point(uv, 3.0 * sigma_mm)
    rows, cols, vals = [], [], []
    for i, nb in enumerate(neighbours):
        nb = np.asarray(nb, dtype=np.intp)
        d = uv[nb] - uv[i]
        w = np.exp(-0.5 * (d**2).sum(axis=1) / sigma_mm**2)
        x = np.column_stack([np.ones(len(nb)), d])
        xtw = x.T * w
        try:
            coef = np.linalg.solve(xtw @ x, xtw)[0]  # row of the intercept: the fitted value at point i
        except np.linalg.LinAlgError:
            coef = w / w.sum()
        rows.append(np.full(len(nb), i))
        cols.append(nb)
        vals.append(coef)
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), (len(uv), len(uv)))


__all__ = ["INTERPOLATIONS", "grid_points", "interpolate", "planning_points", "smoothing_operator"]
