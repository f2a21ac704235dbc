"""Position-resolved feed: the dwell-time schedule that makes a pass remove a given map.

Optical figuring's dwell-time problem (e.g. Wang et al., "UDO", Opt. Express 29, 2021) in the
grinding cell's terms. A pass runs the tool along raster lines cut into chords (the path's
waypoint intervals, 5 mm). On chord j the feed is v_j; with the decision maker's mean feed Ms
the chord's relative dwell is g_j = Ms / v_j, and the removal the pass leaves at a surface
point i is linear in the dwells:
    r_i = sum_j A_ij g_j + f_i,
where column j of A is the depth of the stroke over chord j at the uniform feed Ms (the same
models.removal stroke integral the cell applies, scaled by the cell's estimate of the removal
coefficient) and f the fixed part (the leads, whose dwell the motion profile sets). Given the
wanted removal map b, the schedule solves the bounded, regularised least-squares problem
    min_g  sum_i w_i (r_i - b_i)^2 + mu_s sum_lines sum_j (g_{j+1} - g_j)^2 + mu_0 sum_j (g_j - 1)^2
    s.t.   Ms / v_max <= g_j <= Ms / v_min,
with scipy's bounded least squares (trust-region reflective over a sparse operator). The feed
range becomes a bound on g, the smoothing term keeps the feed changes within what ruckig's
acceleration and jerk limits can follow between chords, and the pull towards g = 1 settles
the dwell where the map does not care (chords beyond the region's edge). The weights w_i are
the points' areas, raised on zones that are already finished so that a neighbour's pass takes
as little from them as its footprint allows.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.optimize import lsq_linear

from models.errors import ConfigError
from models.field import ThicknessField
from models.removal import StrokeTable


def chord_columns(
    field: ThicknessField,
    table: StrokeTable,
    starts_mm: np.ndarray,
    ends_mm: np.ndarray,
    normals: np.ndarray,
    rows: np.ndarray,
    n_rows: int,
    scale: np.ndarray | float = 1.0,
) -> sparse.csc_matrix:
    """Removal of one stroke per chord at the table's feed, as columns over the evaluation points.

    Args:
        field: The thickness field (for the vertices near each chord).
        table: Stroke table of the pass's footprint (force, spindle speed, exponent, feed).
        starts_mm: Chord starts (TCP) [mm], (J, 3).
        ends_mm: Chord ends [mm], (J, 3).
        normals: Surface normal per chord, (J, 3).
        rows: Evaluation row of every field vertex, -1 for vertices not evaluated, (V,).
        n_rows: Number of evaluation rows.
        scale: Factor per chord (or one for all) applied to its column [-].

    Returns:
        (n_rows, J) sparse matrix of depths [mm].
    """
    starts, ends = np.asarray(starts_mm, dtype=float), np.asarray(ends_mm, dtype=float)
    scale = np.broadcast_to(np.asarray(scale, dtype=float), (len(starts),))
    data, ri, ci = [], [], []
    for j in range(len(starts)):
        idx, depth = field.stroke_depth(table, starts[j], ends[j], normals[j])
        r = rows[idx]
        keep = (r >= 0) & (depth > 0)
        data.append(depth[keep] * scale[j])
        ri.append(r[keep])
        ci.append(np.full(int(keep.sum()), j))
    data = np.concatenate(data) if data else np.empty(0)
    ri = np.concatenate(ri).astype(np.intp) if ri else np.empty(0, np.intp)
    ci = np.concatenate(ci).astype(np.intp) if ci else np.empty(0, np.intp)
    return sparse.csc_matrix((data, (ri, ci)), shape=(n_rows, len(starts)))


@dataclass(frozen=True)
class DwellProblem:
    """A dwell-time problem over one region's evaluation points.

    Attributes:
        influence: Removal per unit relative dwell of each free chord [mm], (N, J) sparse.
        fixed_mm: Removal of the chords with a set dwell (leads) [mm], (N,).
        target_mm: Wanted removal [mm], (N,).
        weight: Weight of each point's squared error [-], (N,), >= 0.
        lower: Smallest relative dwell per chord [-], (J,).
        upper: Largest relative dwell per chord [-], (J,).
        chains: Index arrays of chords that follow one another along a line (for smoothing).
    """

    influence: sparse.spmatrix
    fixed_mm: np.ndarray
    target_mm: np.ndarray
    weight: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    chains: tuple[np.ndarray, ...]


def _difference_operator(chains: tuple[np.ndarray, ...], n: int) -> sparse.csr_matrix:
    rows, cols, vals, k = [], [], [], 0
    for c in chains:
        c = np.asarray(c, dtype=np.intp)
        for a, b in itertools.pairwise(c):
            rows += [k, k]
            cols += [a, b]
            vals += [-1.0, 1.0]
            k += 1
    return sparse.csr_matrix((vals, (rows, cols)), shape=(k, n))


NORM_FLOOR = 0.05
"""Smallest chord norm the regularisation is scaled to, relative to the mean chord's [-]."""


def _chord_norms(wa: sparse.spmatrix) -> np.ndarray:
    """Each chord's squared weighted column norm, floored at NORM_FLOOR of the mean, (J,).

    The smoothing and the prior are scaled chord by chord to these, so that every chord's
    dwell is held as firmly relative to what its own removal counts in the fit. Scaled to the
    mean chord instead, a chord whose footprint covers few of the region's points (at a
    region's corner a quarter of the footprint, at its edges half) is held several times more
    firmly to its neighbours and to g = 1 than one inside, and such chords fell 15-30 % short of
    the corner's wanted removal round after round. The floor keeps chords beyond the region
    (norm 0) settled at g = 1.
    """
    norm2 = np.asarray(wa.multiply(wa).sum(axis=0)).ravel()
    mean = float(norm2.mean()) if norm2.size and norm2.mean() > 0 else 1.0
    return np.maximum(norm2, NORM_FLOOR * mean)


def solve_dwell(
    problem: DwellProblem, smoothing: float = 0.3, prior: float = 0.01, over_weight: float = 1.0, rounds: int = 3
) -> np.ndarray:
    """Relative dwell per chord that best makes the pass remove the target map.

    Removing too much is worse than too little: what a pass leaves is measured and taken off
    by the next, what it takes too much is lost. With ``over_weight`` > 1 the fit is repeated
    (iteratively reweighted least squares) with the points it over-removed weighted that much
    more, which moves the unavoidable misfit of steep spots to the side of too little.

    Args:
        problem: The dwell problem.
        smoothing: Weight mu_s of the dwell differences along a line, relative to the mean
            squared weighted column norm of the influence [-].
        prior: Weight mu_0 of the pull towards the uniform dwell g = 1, relative likewise [-].
        over_weight: Weight factor of the points the fit over-removes [-], >= 1.
        rounds: Fits with over_weight > 1 (the first is the plain one).

    Returns:
        g per chord, within [lower, upper], (J,).
    """
    a = sparse.csr_matrix(problem.influence)
    j = a.shape[1]
    lo, hi = np.asarray(problem.lower, dtype=float), np.asarray(problem.upper, dtype=float)
    if lo.shape != (j,) or hi.shape != (j,) or np.any(lo > hi) or np.any(lo < 0):
        raise ConfigError(f"dwell bounds must be (J,) = ({j},) with 0 <= lower <= upper")
    if j == 0:
        return np.empty(0)
    if np.all(hi - lo < 1e-12):
        return lo.copy()
    weight = np.maximum(np.asarray(problem.weight, dtype=float), 0.0)
    wanted = problem.target_mm - problem.fixed_mm
    d = _difference_operator(problem.chains, j)
    factor = np.ones(len(weight))
    for _ in range(max(1, rounds) if over_weight > 1.0 else 1):
        w = np.sqrt(weight * factor)
        wa = sparse.diags(w) @ a
        norm2 = _chord_norms(wa)
        pair = np.exp(0.5 * (abs(d) @ np.log(norm2)))  # geometric mean of the two chords' norms
        smooth = sparse.diags(np.sqrt(smoothing * pair)) @ d
        blocks = [wa, smooth, sparse.diags(np.sqrt(prior * norm2))]
        b = np.concatenate([w * wanted, np.zeros(d.shape[0]), np.sqrt(prior * norm2)])
        res = lsq_linear(
            sparse.vstack(blocks).tocsr(), b, bounds=(lo, hi + 1e-12), method="trf", lsmr_tol="auto", max_iter=200
        )
        g = np.clip(res.x, lo, hi)
        factor = np.where(a @ g > wanted, over_weight, 1.0)
    return g


__all__ = ["DwellProblem", "chord_columns", "solve_dwell"]
