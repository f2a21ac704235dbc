"""Per-point filter of the gauge readings over the passes: each point's thickness, less noisy than one reading.

The cell reads every gauge point after every pass, with noise (5 um). A point's deviation from
its zone's mean is mostly the coat's unevenness, which persists from pass to pass, so the
readings of all passes hold it, not only the last. Each point gets a scalar Kalman filter:
  * predict: the pass removed what was planned at the point, scaled by what was measured on its
    zone as a whole (the zone mean averages the noise of all its points away): x_i -= r_i, and
    the variance grows by (point_cv r_i)^2 for what varies from point to point within a pass;
  * update: the new reading y_i with the gauge variance sigma^2.
models.region_map uses it for the points of a region's map. (models.point_filter, the zone
state's filter, tracks offsets from the zone mean instead, for zones of equal point counts.)
"""

from __future__ import annotations

import numpy as np

from models.errors import check_range


class ThicknessFilter:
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

    def predict(self, removal_mm) -> None:
        """Carry the estimates over a pass that removed ``removal_mm`` at each point [mm], (G,)."""
        r = np.maximum(np.asarray(removal_mm, dtype=float), 0.0)
        self.x = self.x - r
        self.p = self.p + (self.point_cv * r) ** 2

    def update(self, readings_mm, points=None) -> None:
        """Fold new readings into the estimates of ``points`` (a mask or indices; all if None)."""
        sel = np.arange(len(self.x)) if points is None else points
        y = np.asarray(readings_mm, dtype=float)
        p = self.p[sel]
        gain = p / (p + self.sigma**2) if self.sigma > 0 else np.ones_like(p)
        self.x[sel] = self.x[sel] + gain * (y - self.x[sel])
        self.p[sel] = (1.0 - gain) * p


__all__ = ["ThicknessFilter"]
