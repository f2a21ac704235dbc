"""The cell's map of a region's thickness: predicted from every pass's planned removal, corrected by the gauge.

The gauge reads a region at a few points; the feed schedule needs the thickness everywhere.
Interpolating the latest readings anew each round would forget what the cell knows between
the points: each pass's planned removal map (the schedule's own stroke integral), which puts
one zone's pass on one zone's lines and only its footprint's spill on the neighbour. The map
therefore is a prediction with corrections:
  1. after a round, each pass's planned removal, scaled by the measured removal factor of the
     zone it was made for (the zone's measured mean removal over what was planned at its gauge
     points: the pass's own variation and the rate estimate's error), is taken off the map;
  2. every gauge point's thickness is filtered over the passes (models.gauge_filter), and the
     map's misfit at the points (filtered value - map) is interpolated over the region
     (models.gauge_map) and added, so that the map passes through the filtered points.
Between the points the map keeps the passes' planned pattern (the line ripple too), which the
20 mm grid cannot see but the next round's schedule can take back.
"""

from __future__ import annotations

import numpy as np

from models.errors import ConfigError
from models.gauge_filter import ThicknessFilter
from models.gauge_map import interpolation_weights


class RegionMap:
    """Estimated thickness at every point of a region [mm]."""

    def __init__(self, uv_mm, gauge_rows, readings_mm, groups, sigma_mm: float, method: str = "kriging"):
        """Start from the first readings, interpolated.

        Args:
            uv_mm: Region points in surface coordinates [mm], (M, 2).
            gauge_rows: Row of each gauge point among the region points, (G,).
            readings_mm: First readings [mm], (G,).
            groups: Zone of each gauge point, (G,): the unit a pass's measured factor is taken on.
            sigma_mm: Gauge noise [mm].
            method: Interpolation of the readings (models.gauge_map.INTERPOLATIONS).
        """
        self.uv = np.asarray(uv_mm, dtype=float)
        self.rows = np.asarray(gauge_rows, dtype=np.intp)
        self.groups = np.asarray(groups)
        if self.rows.shape != self.groups.shape or len(np.asarray(readings_mm)) != len(self.rows):
            raise ConfigError("region map: gauge rows, readings and groups must have one entry per gauge point")
        self.method = method
        self.filter = ThicknessFilter(readings_mm, sigma_mm)
        self.weights = interpolation_weights(self.uv[self.rows], self.filter.x, self.uv, method, sigma_mm)
        """The interpolation as a matrix (M, G) (models.gauge_map.interpolation_weights), fitted
        to the first readings: the map is the first readings through it, and every correction
        goes through the same one."""
        self.values = self.weights @ self.filter.x

    def factors(self, planned_mm: np.ndarray, readings: dict) -> dict:
        """Measured over planned removal of the round, per measured group (zone) [-].

        Args:
            planned_mm: The round's planned removal over the region [mm], (M,).
            readings: Group -> its new readings [mm], in the order of its gauge points.
        """
        out = {}
        for g, y in readings.items():
            m = self.groups == g
            plan = float(planned_mm[self.rows[m]].mean())
            measured = float(self.filter.x[m].mean() - np.mean(y))
            out[g] = measured / plan if plan > 1e-12 else 1.0
        return out

    def step(self, passes: list[tuple[object, np.ndarray]], readings: dict) -> np.ndarray:
        """Fold in a round: take off each pass's planned removal at its zone's factor, then the readings.

        Args:
            passes: (group, planned removal over the region [mm], (M,)) of each pass of the round.
            readings: Group -> its new readings [mm] (groups not gauged keep their estimate).

        Returns:
            The updated map [mm], (M,).
        """
        planned = sum((r for _, r in passes), np.zeros(len(self.uv)))
        factor = self.factors(planned, readings)
        removal = sum((factor.get(g, 1.0) * r for g, r in passes), np.zeros(len(self.uv)))
        self.values = self.values - removal
        self.filter.predict(removal[self.rows])
        for g, y in readings.items():
            self.filter.update(np.asarray(y, dtype=float), self.groups == g)
        misfit = self.filter.x - self.values[self.rows]
        self.values = self.values + self.weights @ misfit
        return self.values

    def at_gauge(self, group) -> np.ndarray:
        """Filtered thickness at one group's gauge points [mm]."""
        return self.filter.x[self.groups == group].copy()


__all__ = ["RegionMap"]
