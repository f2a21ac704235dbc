"""Thickness gauge: measurement points on a grid in each zone, read with noise."""

from __future__ import annotations

import numpy as np

from models.errors import ConfigError
from models.realism import GAUGE_SIGMA_MM

GAUGE_GRID_MM = 20.0
"""Spacing of the gauge points inside a zone [mm] (paper section 4.2)."""


def gauge_points(vertices_mm: np.ndarray, zone: np.ndarray, grid_mm: float = GAUGE_GRID_MM) -> dict:
    """Pick one vertex per ``grid_mm`` voxel of each zone: the vertex nearest the voxel centre.

    Args:
        vertices_mm: Vertex positions [mm], shape (V, 3).
        zone: Zone label per vertex, shape (V,); labels < 0 are skipped.
        grid_mm: Grid spacing [mm].

    Returns:
        Mapping zone label -> sorted vertex indices of its gauge points.
    """
    if not grid_mm > 0:
        raise ConfigError(f"gauge grid_mm = {grid_mm!r} must be > 0")
    v = np.asarray(vertices_mm, dtype=float)
    out = {}
    for z in np.unique(zone[zone >= 0]):
        idx = np.flatnonzero(zone == z)
        cell = np.floor(v[idx] / grid_mm)
        dist = np.linalg.norm(v[idx] - (cell + 0.5) * grid_mm, axis=1)
        _, inv = np.unique(cell, axis=0, return_inverse=True)
        order = np.lexsort((dist, inv.ravel()))
        first = order[np.r_[True, np.diff(inv.ravel()[order]) != 0]]
        out[int(z)] = np.sort(idx[first])
    return out


def measure(true_mm, rng: np.random.Generator, sigma_mm: float = GAUGE_SIGMA_MM) -> np.ndarray:
    """Gauge readings of true thicknesses with Gaussian noise, never below 0 [mm]."""
    t = np.asarray(true_mm, dtype=float)
    return np.maximum(t + rng.normal(0.0, sigma_mm, size=t.shape), 0.0)
