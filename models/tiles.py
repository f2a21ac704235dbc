"""Removal zones that tile a region: rectangles in surface coordinates, split until their excess is even enough.

With position-resolved feed a pass removes a map proportional to the measured excess (thickness
above target + aim), so a zone no longer needs a near-constant allowance: it needs an excess
whose largest and smallest values stay within a ratio that the feed can shape (removal scales
as 1 / feed, so the feed range 2-10 mm/s shapes at most 5:1 in one pass). Zones are therefore
cut k-d-tree fashion: the region's rectangle in (u, v) (u across the raster lines, v along
them) is split, always at the cut that leaves the smaller worst ratio on its two sides, until
each tile's ratio is at most ``max_ratio`` or a further cut would leave a side smaller than
``min_size_mm``. Cuts across u fall midway between raster lines of the region's common line
grid, so two abutting zones' lines continue the same spacing across their border and their
coverage adds up evenly there; cuts across v may fall anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.errors import ConfigError, check_range


@dataclass(frozen=True)
class Tile:
    """One rectangular zone of a region in surface coordinates.

    Attributes:
        lo_mm: (u, v) of its lower corner [mm].
        hi_mm: (u, v) of its upper corner [mm].
        members: Indices of the region points inside it.
        ratio: Largest over smallest excess of its points [-].
    """

    lo_mm: tuple[float, float]
    hi_mm: tuple[float, float]
    members: np.ndarray
    ratio: float


def excess_ratio(excess_mm: np.ndarray, floor_mm: float) -> float:
    """Largest over smallest excess, with excesses below ``floor_mm`` counted as the floor [-]."""
    e = np.maximum(np.asarray(excess_mm, dtype=float), floor_mm)
    return float(e.max() / e.min()) if e.size else 1.0


def tile_region(
    uv_mm: np.ndarray,
    excess_mm: np.ndarray,
    max_ratio: float,
    min_size_mm: float,
    line_origin_mm: float,
    line_spacing_mm: float,
    floor_mm: float = 0.025,
    v_step_mm: float = 5.0,
    axes: tuple[int, ...] = (0, 1),
) -> list[Tile]:
    """Cut a region into rectangular zones whose excess ratio is at most ``max_ratio``.

    Args:
        uv_mm: Region points in surface coordinates [mm], (M, 2).
        excess_mm: Estimated excess (thickness - target - aim) at those points [mm], (M,).
        max_ratio: Largest excess ratio a zone may hold [-], >= 1.
        min_size_mm: Smallest side a zone may have [mm].
        line_origin_mm: u of a border between two raster lines of the region's grid [mm].
        line_spacing_mm: Raster line spacing [mm].
        floor_mm: Excess below which a point counts as needing (almost) nothing [mm].
        v_step_mm: Spacing of the candidate cuts across v [mm].
        axes: Which cuts are allowed: 0 across u (between raster lines: zones become strips of
            whole lines, so no line crosses a zone border), 1 across v.

    Returns:
        The tiles, ordered by (u, v) of their lower corners; together they hold every point once.
    """
    uv = np.asarray(uv_mm, dtype=float)
    e = np.asarray(excess_mm, dtype=float)
    if uv.ndim != 2 or uv.shape[1] != 2 or e.shape != (len(uv),) or len(uv) == 0:
        raise ConfigError(f"tile_region needs (M, 2) points and (M,) excesses, got {uv.shape} and {e.shape}")
    check_range("zoning.max_ratio", max_ratio, 1.0, 100.0)
    check_range("zoning.min_size_mm", min_size_mm, 1.0, 1e4, "mm")
    lo, hi = uv.min(axis=0), uv.max(axis=0) + 1e-9
    out: list[Tile] = []
    stack = [(lo, hi, np.arange(len(uv)))]
    while stack:
        tlo, thi, members = stack.pop()
        ratio = excess_ratio(e[members], floor_mm)
        cut = (
            None
            if ratio <= max_ratio
            else _best_cut(
                uv, e, members, tlo, thi, min_size_mm, floor_mm, line_origin_mm, line_spacing_mm, v_step_mm, axes
            )
        )
        if cut is None:
            out.append(Tile((float(tlo[0]), float(tlo[1])), (float(thi[0]), float(thi[1])), members, ratio))
            continue
        axis, at = cut
        below = uv[members, axis] < at
        upper_hi, lower_lo = thi.copy(), tlo.copy()
        upper_hi[axis], lower_lo[axis] = at, at
        stack.append((tlo, upper_hi, members[below]))
        stack.append((lower_lo, thi, members[~below]))
    out.sort(key=lambda t: (t.lo_mm[0], t.lo_mm[1]))
    return out


def _best_cut(uv, e, members, lo, hi, min_size, floor, origin, spacing, v_step, axes):
    """(axis, position) of the cut leaving the smallest worst ratio, or None if no cut is allowed."""
    best, best_cost = None, np.inf
    for axis in axes:
        if axis == 0:
            k0 = np.ceil((lo[0] + min_size - origin) / spacing)
            k1 = np.floor((hi[0] - min_size - origin) / spacing)
            cand = origin + spacing * np.arange(k0, k1 + 1)
        else:
            n = int(np.floor((hi[1] - lo[1] - 2.0 * min_size) / v_step))
            cand = lo[1] + min_size + v_step * np.arange(n + 1)
        x = uv[members, axis]
        for at in cand:
            below = x < at
            if below.all() or not below.any():
                continue
            cost = max(excess_ratio(e[members[below]], floor), excess_ratio(e[members[~below]], floor))
            if cost < best_cost - 1e-9:
                best, best_cost = (axis, float(at)), cost
    return best


__all__ = ["Tile", "excess_ratio", "tile_region"]
