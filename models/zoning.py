"""Coated regions, their uneven initial thickness, and removal zones of near-equal allowance.

Paper section 4.2: each coated region (one coating, target and sandpaper) is gauged on a
20 mm grid and divided into removal zones whose allowance (measured thickness - target) is
nearly equal, because one parameter set per zone removes uniformly. Zones here are built in
two steps: (1) the region's gauge readings are sorted by allowance and cut greedily into
groups whose spread (max - min) stays below ``max_spread_mm`` (a fraction of the 0.05 mm band);
(2) each group is split into spatially connected parts (gauge points within 1.5 grid
spacings). Every vertex of the region then belongs to the zone of its nearest gauge point,
so zones are unions of grid cells clipped to the region.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from models.errors import ConfigError, check_range
from models.gauge import GAUGE_GRID_MM, gauge_points


@dataclass(frozen=True)
class CoatedRegion:
    """One coated region of a part.

    Attributes:
        name: Identifier used in reports.
        coating: Coating catalogue name.
        target_mm: Target residual thickness [mm].
        grit: FEPA P grit of the sandpaper used on it.
        thickness_mm: (low, high) range of its as-sprayed thickness [mm].
        box_mm: ((xmin, ymin, zmin), (xmax, ymax, zmax)) of the region in the part frame [mm].
    """

    name: str
    coating: str
    target_mm: float
    grit: int
    thickness_mm: tuple[float, float]
    box_mm: tuple[tuple[float, float, float], tuple[float, float, float]]

    def vertices(self, vertices_mm: np.ndarray) -> np.ndarray:
        """Indices of the part's vertices inside the region's box."""
        lo, hi = np.asarray(self.box_mm[0]), np.asarray(self.box_mm[1])
        v = np.asarray(vertices_mm)
        return np.flatnonzero(np.all((v >= lo) & (v <= hi), axis=1))


@dataclass(frozen=True)
class Zone:
    """A removal zone.

    Attributes:
        label: Zone number, unique over the part.
        region: Name of the region it belongs to.
        vertices: Indices of its vertices.
        gauge: Indices of its gauge-point vertices.
        allowance_mm: Mean measured allowance when the zone was made [mm].
        spread_mm: Max - min measured allowance at its gauge points [mm].
    """

    label: int
    region: str
    vertices: np.ndarray
    gauge: np.ndarray
    allowance_mm: float
    spread_mm: float


def sprayed_thickness(
    vertices_mm: np.ndarray,
    region: CoatedRegion,
    rng: np.random.Generator,
    patches: int = 3,
    ripple_mm: float = 0.006,
    patch_mm: float = 60.0,
) -> np.ndarray:
    """As-sprayed thickness over a region: a few coats of different build, gently rippled.

    Args:
        vertices_mm: Region vertex positions [mm], (M, 3).
        region: The region; its thickness range bounds the patch levels.
        rng: Random generator (the part's seed).
        patches: Number of patches of different build.
        ripple_mm: Amplitude of the smooth variation inside a patch [mm].
        patch_mm: Wavelength of that variation [mm].

    Returns:
        Thickness per vertex [mm], (M,).
    """
    v = np.asarray(vertices_mm, dtype=float)
    seeds = v[rng.choice(len(v), size=min(patches, len(v)), replace=False)]
    levels = rng.uniform(*region.thickness_mm, size=len(seeds))
    patch = cKDTree(seeds).query(v)[1]
    phase = rng.uniform(0, 2 * np.pi, 3)
    k = 2 * np.pi / patch_mm
    ripple = (
        ripple_mm * np.sin(k * v[:, 0] + phase[0]) * np.sin(k * v[:, 1] + phase[1]) * np.cos(k * v[:, 2] + phase[2])
    )
    return levels[patch] + ripple


def removal_zones(
    vertices_mm: np.ndarray,
    region: CoatedRegion,
    region_vertices: np.ndarray,
    measured_mm: dict[int, float] | np.ndarray,
    max_spread_mm: float,
    first_label: int = 0,
    grid_mm: float = GAUGE_GRID_MM,
) -> list[Zone]:
    """Divide a region into removal zones of near-equal measured allowance.

    Args:
        vertices_mm: All vertex positions of the part [mm], (V, 3).
        region: The region.
        region_vertices: Indices of its vertices.
        measured_mm: Gauge reading per vertex of the part [mm], (V,) (read at gauge points).
        max_spread_mm: Largest allowance spread allowed inside a zone [mm].
        first_label: Label of the first zone made.
        grid_mm: Gauge grid spacing [mm].

    Returns:
        The zones, labels first_label, first_label + 1, ...
    """
    check_range("zoning.max_spread_mm", max_spread_mm, 1e-4, 1.0, "mm")
    if len(region_vertices) == 0:
        raise ConfigError(f"region {region.name!r} contains no vertex of the part")
    v = np.asarray(vertices_mm, dtype=float)
    label = np.full(len(v), -1)
    label[region_vertices] = 0
    gp = gauge_points(v, label, grid_mm)[0]
    allowance = np.asarray(measured_mm, dtype=float)[gp] - region.target_mm
    groups = _allowance_groups(allowance, max_spread_mm)
    pairs = cKDTree(v[gp]).query_pairs(1.5 * grid_mm, output_type="ndarray")
    same = groups[pairs[:, 0]] == groups[pairs[:, 1]]
    p = pairs[same]
    graph = coo_matrix((np.ones(len(p)), (p[:, 0], p[:, 1])), shape=(len(gp), len(gp)))
    n_comp, comp = connected_components(graph, directed=False)
    nearest = cKDTree(v[gp]).query(v[region_vertices])[1]
    zones = []
    for c in range(n_comp):
        members = np.flatnonzero(comp == c)
        verts = region_vertices[np.isin(nearest, members)]
        a = allowance[members]
        zones.append(Zone(first_label + c, region.name, verts, gp[members], float(a.mean()), float(np.ptp(a))))
    return zones


def _allowance_groups(allowance: np.ndarray, max_spread: float) -> np.ndarray:
    """Greedy 1-D cut of sorted allowances into groups of spread <= max_spread; group per point."""
    order = np.argsort(allowance)
    group = np.empty(len(allowance), dtype=np.int64)
    g, start = 0, allowance[order[0]]
    for i in order:
        if allowance[i] - start > max_spread:
            g, start = g + 1, allowance[i]
        group[i] = g
    return group
