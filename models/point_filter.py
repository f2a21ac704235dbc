"""Per-point Kalman filter of a zone's gauge points: each point's offset from the zone mean.

A zone's gauge points do not sit at its mean: the coat is uneven inside a zone (its build,
striping, the zoning's allowance spread) and a pass removes a little more at some points than
at others. That offset mostly persists from pass to pass, and every pass's readings hold it,
so a filter over the passes knows each point far better than one reading (5 um noise) does.

Model, per zone and gauge point i (arrays of N zones x P points):
    offset_i' = offset_i - depth (u_i - mean(u)) + w_i,   var(w_i) = (cv_point depth u_i)^2
    y_i       = r_i - mean(r) = offset_i + v_i,            var(v_i) = sigma^2 (1 - 1/P)
with depth the pass's mean removal [mm], u_i the planned removal at point i relative to the
pass's mean (ones for a uniform pass; a shaped feed plans u_i != 1), cv_point the per-point
removal variation of a pass, r_i the readings and sigma the gauge noise. The readings' small
negative correlation through their own mean (-sigma^2 / P) is neglected. The first readings of
a zone start the filter from the prior N(0, s0^2); when s0 is not given it is set from those
readings themselves (empirical Bayes: their spread less the gauge's share, at least
``prior_floor_mm``), so the same filter serves a 4 um spread in the zone MDP and a 25 um
allowance spread in a zone of the cell.

The floor is 3 um. Ten readings with 5 um of noise estimate a few um of spread as a difference
of two variances with about 47 % relative error, so the estimate of a 4 um spread falls below
3 um in about a third of the zones. A prior much below that holds every offset near zero with
a std of about the prior's, and the lowest point then reads several of its stated std too high
just where a finishing pass is planned on it (tests/test_decision_bridge.py measures the tail).
No sprayed coat is even to less than a few um, so the floor costs nothing where the spread is
real.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.errors import ConfigError
from models.realism import GAUGE_SIGMA_MM, POINT_CV


@dataclass(frozen=True)
class PointFilterConfig:
    """Settings of the per-point filter.

    Attributes:
        gauge_sigma_mm: Standard deviation of one gauge reading [mm].
        point_cv: Per-point variation of a pass's removal, relative to the pass's depth [-].
        prior_sigma_mm: Prior std of the offsets before the first readings [mm]; None: set
            from the first readings (empirical Bayes, module docstring).
        prior_floor_mm: Smallest prior std the empirical-Bayes prior may take [mm].
    """

    gauge_sigma_mm: float = GAUGE_SIGMA_MM
    point_cv: float = POINT_CV
    prior_sigma_mm: float | None = None
    prior_floor_mm: float = 0.003

    def __post_init__(self) -> None:
        if not self.gauge_sigma_mm > 0.0:
            raise ConfigError(f"point filter gauge_sigma_mm = {self.gauge_sigma_mm!r} must be > 0")
        if not self.point_cv >= 0.0:
            raise ConfigError(f"point filter point_cv = {self.point_cv!r} must be >= 0")
        if self.prior_sigma_mm is not None and not self.prior_sigma_mm > 0.0:
            raise ConfigError(f"point filter prior_sigma_mm = {self.prior_sigma_mm!r} must be > 0 or None")


class PointFilter:
    """Offsets of every gauge point from its zone's mean, for N zones of P points each.

    Args:
        num_zones: Zones N filtered side by side.
        num_points: Gauge points P per zone.
        config: Filter settings.
    """

    def __init__(self, num_zones: int, num_points: int, config: PointFilterConfig | None = None) -> None:
        if num_zones < 1 or num_points < 2:
            raise ConfigError(f"point filter needs >= 1 zone and >= 2 points; got {num_zones}, {num_points}")
        self.cfg = config or PointFilterConfig()
        self.n, self.p = int(num_zones), int(num_points)
        self.offset = np.zeros((self.n, self.p))
        """Estimated offset of each point from its zone's mean [mm], (N, P)."""
        self.var = np.zeros((self.n, self.p))
        """Variance of each estimate [mm^2], (N, P)."""
        self._r = self.cfg.gauge_sigma_mm**2 * (1.0 - 1.0 / self.p)

    def _rows(self, readings, rows) -> tuple[np.ndarray, np.ndarray]:
        idx = np.arange(self.n) if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.intp))
        r = np.asarray(readings, dtype=float).reshape(idx.size, self.p)
        return idx, r - r.mean(axis=1, keepdims=True)

    def start(self, readings, rows=None) -> None:
        """Start zones from their first readings (N', P) [mm]; ``rows`` picks the zones (all if None)."""
        idx, y = self._rows(readings, rows)
        if idx.size == 0:
            return
        if self.cfg.prior_sigma_mm is None:
            spread = y.var(axis=1, ddof=1) - self._r
            prior = np.maximum(spread, self.cfg.prior_floor_mm**2)
        else:
            prior = np.full(idx.size, self.cfg.prior_sigma_mm**2)
        self.offset[idx] = 0.0
        self.var[idx] = prior[:, None]
        self._update(idx, y)

    def predict(self, depth_mm, planned=None, rows=None) -> None:
        """Carry the estimates over a pass of mean depth ``depth_mm`` (N',) [mm].

        Args:
            depth_mm: The pass's mean removal [mm] (negative values count as zero).
            planned: Planned removal at each point relative to the pass's mean depth, (N', P)
                [-]; ones (a uniform pass) when None.
            rows: Zones the pass was made on (all if None).
        """
        idx = np.arange(self.n) if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.intp))
        d = np.maximum(np.broadcast_to(np.asarray(depth_mm, dtype=float), (idx.size,)), 0.0)[:, None]
        u = (
            np.ones((idx.size, self.p))
            if planned is None
            else np.asarray(planned, dtype=float).reshape(idx.size, self.p)
        )
        self.offset[idx] -= d * (u - u.mean(axis=1, keepdims=True))
        self.var[idx] += (self.cfg.point_cv * d * u) ** 2

    def update(self, readings, rows=None) -> None:
        """Fold new readings (N', P) [mm] of the zones ``rows`` (all if None) into the estimates."""
        idx, y = self._rows(readings, rows)
        self._update(idx, y)

    def _update(self, idx: np.ndarray, y: np.ndarray) -> None:
        gain = self.var[idx] / (self.var[idx] + self._r)
        self.offset[idx] += gain * (y - self.offset[idx])
        self.var[idx] *= 1.0 - gain

    def after_pass(self, readings, depth_mm, planned=None, rows=None) -> None:
        """``predict`` over a pass, then ``update`` with the readings taken after it."""
        self.predict(depth_mm, planned, rows)
        self.update(readings, rows)

    def extremes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Lowest and highest estimated offsets and their standard deviations [mm], each (N,).

        Returns:
            ``(low, low_sd, high, high_sd)``: the smallest offset estimate of each zone and the
            std of that estimate, and the same for the largest.
        """
        lo, hi = np.argmin(self.offset, axis=1), np.argmax(self.offset, axis=1)
        rows = np.arange(self.n)
        sd = np.sqrt(self.var)
        return self.offset[rows, lo], sd[rows, lo], self.offset[rows, hi], sd[rows, hi]
