"""The gauge map of a region: measurement points on a grid, and their readings interpolated over it.

The cell gauges each coated region on a regular grid (20 mm by default, paper section 4.2) in
the region's surface coordinates (u across the raster lines, v along them), from one edge to
the other (or an inset from them, ``episode.gauge_edge_inset_mm``). Between the points
the thickness is estimated by interpolating the readings:
  * ``"kriging"`` (default): the best linear unbiased predictor of a Gaussian random field
    with a linear trend (universal kriging), its squared-exponential covariance fitted to the
    readings by restricted maximum likelihood, the gauge's own noise as the nugget
    (``kriging_fit``). A sprayed coat is such a field (models.spray: Gaussian build
    differences over tens of mm); on 20 mm grids over 160 x 120 mm regions of the default's
    spray model its map error was 4.4 um rms against 6.0 um for the thin-plate spline, and
    its 99.9th percentile 13 um against 23 um, which is what decides whether a point between
    the gauge points ends below the target;
  * ``"rbf"``: a thin-plate spline with a linear trend (scipy RBFInterpolator), the smoothest
    interpolant of scattered data, exact at the readings (their noise included);
  * ``"linear"``: piecewise linear on the Delaunay triangulation, nearest reading outside it;
  * ``"nearest"``: the nearest reading (what a zone-mean controller implicitly assumes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.interpolate import LinearNDInterpolator, RBFInterpolator
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from models.errors import ConfigError, check_range

INTERPOLATIONS = ("kriging", "rbf", "linear", "nearest")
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


@dataclass(frozen=True)
class KrigingModel:
    """A fitted covariance of a region's readings: ``signal^2 exp(-d^2 / 2 length^2)`` plus the nugget.

    Attributes:
        length_mm: Correlation length [mm].
        signal_mm: Standard deviation of the field about its linear trend [mm].
        noise_mm: Standard deviation of one reading (the gauge's noise) [mm].
    """

    length_mm: float
    signal_mm: float
    noise_mm: float

    def covariance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Covariance of the field (nugget not included) between points a (A, 2) and b (B, 2)."""
        d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=-1)
        return self.signal_mm**2 * np.exp(-0.5 * d2 / self.length_mm**2)


def _trend(uv: np.ndarray, centre: np.ndarray, scale: float) -> np.ndarray:
    """Linear trend basis [1, u, v] on centred, scaled coordinates, (N, 3)."""
    x = (uv - centre) / scale
    return np.column_stack([np.ones(len(uv)), x])


def _cholesky_solve(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``K^-1 x`` for ``K = c c^T`` (c lower triangular)."""
    return np.linalg.solve(c.T, np.linalg.solve(c, x))


def _reml(log_params: np.ndarray, d2: np.ndarray, y: np.ndarray, h: np.ndarray, noise2: float) -> float:
    """Minus twice the restricted log likelihood of the readings (constant dropped)."""
    length, signal = np.exp(log_params)
    k = signal**2 * np.exp(-0.5 * d2 / length**2) + noise2 * np.eye(len(y))
    try:
        c = np.linalg.cholesky(k)
    except np.linalg.LinAlgError:
        return 1e30
    ki_h, ki_y = _cholesky_solve(c, h), _cholesky_solve(c, y)
    m = h.T @ ki_h
    try:
        cm = np.linalg.cholesky(m)
    except np.linalg.LinAlgError:
        return 1e30
    beta = np.linalg.solve(m, h.T @ ki_y)
    r = y - h @ beta
    quad = float(r @ _cholesky_solve(c, r))
    return float(2.0 * np.log(np.diag(c)).sum() + 2.0 * np.log(np.diag(cm)).sum() + quad)


def kriging_fit(uv_points: np.ndarray, values: np.ndarray, noise_mm: float) -> KrigingModel:
    """The covariance of the readings by restricted maximum likelihood, the nugget fixed at the gauge's noise.

    The correlation length is searched from half the gauge spacing to ten times the points'
    extent, the signal from a thousandth to ten times the readings' spread; several starts
    keep the search off local optima. A flat coat (readings that differ by their noise only)
    gets a small signal, and its map is the trend.

    Args:
        uv_points: Gauge point coordinates [mm], (G, 2).
        values: Readings [mm], (G,).
        noise_mm: Standard deviation of one reading [mm].
    """
    p = np.asarray(uv_points, dtype=float)
    y = np.asarray(values, dtype=float)
    extent = float(np.ptp(p, axis=0).max())
    spacing = float(np.median(cKDTree(p).query(p, k=2)[0][:, 1]))
    h = _trend(p, p.mean(axis=0), max(extent, 1e-9))
    d2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(axis=-1)
    spread = max(float(np.std(y)), 1e-4, 3.0 * noise_mm)
    noise2 = max(noise_mm, 1e-4 * spread) ** 2
    bounds = [(np.log(0.5 * spacing), np.log(10.0 * extent)), (np.log(1e-3 * spread), np.log(10.0 * spread))]
    best = None
    for length in (spacing, 2.5 * spacing, 0.5 * extent, 2.0 * extent):
        x0 = np.clip([np.log(length), np.log(spread)], [b[0] for b in bounds], [b[1] for b in bounds])
        res = minimize(_reml, x0, args=(d2, y, h, noise2), method="L-BFGS-B", bounds=bounds)
        if best is None or res.fun < best.fun:
            best = res
    length, signal = np.exp(best.x)
    return KrigingModel(float(length), float(signal), float(np.sqrt(noise2)))


def kriging_weights(model: KrigingModel, uv_points: np.ndarray, uv_query: np.ndarray) -> np.ndarray:
    """Universal-kriging weights W (M, G): the map at the query points is ``W @ readings``.

    With K the readings' covariance (nugget included), H and h the linear trend's basis at the
    points and the queries, k the covariance between queries and points:
    ``W = h A + k K^-1 (I - H A)``, ``A = (H^T K^-1 H)^-1 H^T K^-1``. W reproduces any linear
    field exactly (W H = h), and being linear in the readings it maps a correction the same
    way as the readings themselves (models.region_map).
    """
    p = np.asarray(uv_points, dtype=float)
    q = np.asarray(uv_query, dtype=float)
    centre, scale = p.mean(axis=0), max(float(np.ptp(p, axis=0).max()), 1e-9)
    h_p, h_q = _trend(p, centre, scale), _trend(q, centre, scale)
    k = model.covariance(p, p) + model.noise_mm**2 * np.eye(len(p))
    c = np.linalg.cholesky(k)
    ki = _cholesky_solve(c, np.eye(len(p)))
    a = np.linalg.solve(h_p.T @ ki @ h_p, h_p.T @ ki)
    rest = ki @ (np.eye(len(p)) - h_p @ a)
    out = h_q @ a
    for s in range(0, len(q), 4096):  # the query covariance block by block: M x G at most 4096 rows at once
        out[s : s + 4096] += model.covariance(q[s : s + 4096], p) @ rest
    return out


def interpolation_weights(
    uv_points: np.ndarray, values: np.ndarray, uv_query: np.ndarray, method: str = "kriging", noise_mm: float = 0.0
) -> np.ndarray:
    """The interpolation as a matrix W (M, G): the map at the query points is ``W @ values``.

    Every method here is linear in the readings, so a region map can keep W and apply it to
    later corrections (models.region_map). Kriging fits its covariance to ``values`` (the
    first readings) once; the others ignore them. Kriging needs 6 points (its trend has 3
    coefficients and its covariance 2); on fewer it is the thin-plate spline's.

    Args:
        uv_points: Gauge point coordinates [mm], (G, 2).
        values: Readings [mm], (G,).
        uv_query: Where the map is wanted [mm], (M, 2).
        method: One of INTERPOLATIONS.
        noise_mm: Standard deviation of one reading [mm] (kriging's nugget).
    """
    if method not in INTERPOLATIONS:
        raise ConfigError(f"gauge interpolation {method!r}; allowed: {', '.join(INTERPOLATIONS)}")
    p = np.asarray(uv_points, dtype=float)
    q = np.asarray(uv_query, dtype=float)
    g = len(p)
    spread = np.linalg.svd(p - p.mean(axis=0), compute_uv=False) if g > 1 else np.zeros(1)
    if method == "nearest" or g < 4 or spread[-1] < 1e-6 * max(spread[0], 1e-12):
        out = np.zeros((len(q), g))
        out[np.arange(len(q)), cKDTree(p).query(q)[1]] = 1.0
        return out  # too few or collinear points: no surface through them
    if method == "kriging" and g >= 6:
        return kriging_weights(kriging_fit(p, values, noise_mm), p, q)
    if method == "linear":
        out = LinearNDInterpolator(p, np.eye(g))(q)
        near = cKDTree(p).query(q)[1]
        bad = ~np.all(np.isfinite(out), axis=1)
        out[bad] = 0.0
        out[np.flatnonzero(bad), near[bad]] = 1.0
        return out
    return RBFInterpolator(p, np.eye(g), kernel="thin_plate_spline", degree=1)(q)


def interpolate(
    uv_points: np.ndarray, values: np.ndarray, uv_query: np.ndarray, method: str = "kriging", noise_mm: float = 0.0
) -> np.ndarray:
    """Gauge readings at points, interpolated at query points [mm], (M,): ``interpolation_weights`` applied to them."""
    y = np.asarray(values, dtype=float)
    return interpolation_weights(uv_points, y, uv_query, method, noise_mm) @ y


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


__all__ = [
    "INTERPOLATIONS",
    "KrigingModel",
    "grid_points",
    "interpolate",
    "interpolation_weights",
    "kriging_fit",
    "kriging_weights",
    "planning_points",
    "smoothing_operator",
]
