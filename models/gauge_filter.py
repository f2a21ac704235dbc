"""Per-point filter of the gauge readings over the passes: each point's thickness, less noisy than one reading.

The cell reads every gauge point after every pass, with noise (5 um). A point's deviation from
its zone's mean is mostly the coat's unevenness, which persists from pass to pass, so the
readings of all passes hold it, not only the last. Each point gets a scalar Kalman filter:
  * predict: the pass removed the planned removal p_i at the point (the schedule's own map),
    times the pass's common factor c (measured removal over planned, from the zone means,
    which average the noise of all its points away): x_i -= c p_i, and the variance grows by
    (rel p_i)^2 for what varies from point to point within a pass;
  * update: the new reading y_i with the gauge variance sigma^2.
With a uniform pass (p_i equal) this reduces to tracking each point's offset from the mean.
"""

from __future__ import annotations

import numpy as np

from models.errors import check_range


class PointFilter:
    """Filtered thickness of a set of gauge points [mm]."""

    def __init__(self, readings_mm, sigma_mm: float, point_cv: float = 0.03):
        """Start from the first readings.

        Args:
            readings_mm: First gauge readings [mm], (G,).
            sigma_mm: Gauge noise [mm].
            point_cv: Relative variation of one pass's removal from point to point [-].
        """
        self.sigma = check_range("gauge_sigma_mm", sigma_mm, 0.0, 1.0, "mm")
        self.point_cv = check_range("point_cv", point_cv, 0.0, 1.0)
        self.x = np.array(readings_mm, dtype=float)
        self.p = np.full(self.x.shape, max(self.sigma, 1e-6) ** 2)

    def step(self, readings_mm, planned_mm, groups=None) -> np.ndarray:
        """Fold in a pass: predict with the planned removal, update with the new readings.

        Args:
            readings_mm: The readings after the pass [mm], (G,).
            planned_mm: Removal the pass was planned to leave at each point [mm], (G,) (its
                absolute scale does not matter: the measured removal sets it per group).
            groups: Group (zone) of each point, (G,): one common factor per group; None for one.

        Returns:
            The filtered thickness per point [mm], (G,).
        """
        y = np.asarray(readings_mm, dtype=float)
        p_plan = np.maximum(np.asarray(planned_mm, dtype=float), 0.0)
        g = np.zeros(len(y), dtype=int) if groups is None else np.asarray(groups)
        removal = np.zeros_like(self.x)
        for k in np.unique(g):
            m = g == k
            plan = float(p_plan[m].mean())
            measured = float(self.x[m].mean() - y[m].mean())
            removal[m] = p_plan[m] * (measured / plan) if plan > 1e-12 else measured
        self.x = self.x - removal
        self.p = self.p + (self.point_cv * removal) ** 2
        gain = self.p / (self.p + self.sigma**2) if self.sigma > 0 else np.ones_like(self.p)
        self.x = self.x + gain * (y - self.x)
        self.p = (1.0 - gain) * self.p
        return self.x.copy()


__all__ = ["PointFilter"]
