"""Kalman filter of a zone's removal rate: what the paper removes now, from what the gauge measured.

The paper's state Ma (an exponential average of the measured removal, starting at the
catalogue nominal) lags what the paper can do: it starts at a nominal that a task's hidden
factor puts off by up to 30 %, and every heavy pass dulls the paper by several per cent that
the average only follows a pass or more late (on the test tasks it is 7-13 % too high on
average at the 5th to 8th passes, where zones finish; this filter within 1 %, rms 4 %). It
tracks the log of the removal per pass at the reference process, m, per zone:
    predict over a pass:  log m' = log m + Delta,           var' = var + q^2
    measure a pass:       y = log(removed / ratio),          var(y) = cv^2 + (s / removed)^2
with Delta the change of the paper's capability over the pass that the catalogue's wear and
loading model predicts at nominal factors (models.sandpaper), q what that prediction misses,
ratio = D(x) / D(x_ref) the pass's removal per unit rate (models.zone_pass), cv the pass-to-pass
variation and s the gauge noise of the difference of two zone means. A measurement with less
than two s of removal carries no information on the rate and is skipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.errors import ConfigError
from models.realism import PASS_CV


@dataclass(frozen=True)
class RateFilterConfig:
    """Settings of the rate filter.

    Attributes:
        prior_sigma: Std of log m about the catalogue nominal before any pass [-] (a hidden
            removal factor of 0.7-1.3).
        pass_cv: Pass-to-pass variation of the removal [-].
        drift_sigma: Std per pass of what the catalogue's paper model misses of the wear [-].
    """

    prior_sigma: float = 0.25
    pass_cv: float = PASS_CV
    drift_sigma: float = 0.03

    def __post_init__(self) -> None:
        for name in ("prior_sigma", "pass_cv", "drift_sigma"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"rate filter {name} = {getattr(self, name)!r} must be >= 0")


class RateFilter:
    """Removal rates of N zones [mm per pass at the reference process].

    Args:
        num_zones: Zones N.
        removal_sigma_mm: Gauge noise of a zone's measured removal (two zone means) [mm].
        config: Filter settings.
    """

    def __init__(self, num_zones: int, removal_sigma_mm: float, config: RateFilterConfig | None = None) -> None:
        self.cfg = config or RateFilterConfig()
        self.s = float(removal_sigma_mm)
        self.log_m = np.zeros(int(num_zones))
        """Estimated log removal rate [log mm per pass at the reference process], (N,)."""
        self.var = np.zeros(int(num_zones))
        """Its variance, (N,)."""

    def _idx(self, rows) -> np.ndarray:
        return np.arange(self.log_m.size) if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.intp))

    def start(self, nominal_mm, rows=None) -> None:
        """Start zones ``rows`` (all if None) at the catalogue's nominal rate (N',) [mm/pass]."""
        idx = self._idx(rows)
        self.log_m[idx] = np.log(np.maximum(np.broadcast_to(np.asarray(nominal_mm, dtype=float), idx.shape), 1e-9))
        self.var[idx] = self.cfg.prior_sigma**2

    def after_pass(self, removed_mm, ratio, delta_log_cap, rows=None) -> None:
        """Fold in a pass's measured removal, then predict the rate of the next pass.

        Args:
            removed_mm: Measured removal of the pass (mean before - mean after) [mm], (N',).
            ratio: The pass's removal per unit rate, D(x) / D(x_ref) [-], (N',).
            delta_log_cap: The paper's predicted log capability change over the pass [-], (N',).
            rows: Zones the pass was made on (all if None).
        """
        idx = self._idx(rows)
        removed = np.broadcast_to(np.asarray(removed_mm, dtype=float), idx.shape)
        ok = removed > 2.0 * self.s
        safe = np.where(ok, removed, 1.0)
        y = np.log(safe / np.broadcast_to(np.asarray(ratio, dtype=float), idx.shape))
        r = self.cfg.pass_cv**2 + (self.s / safe) ** 2
        gain = np.where(ok, self.var[idx] / (self.var[idx] + r), 0.0)
        self.log_m[idx] += gain * (y - self.log_m[idx])
        self.var[idx] *= 1.0 - gain
        self.log_m[idx] += np.broadcast_to(np.asarray(delta_log_cap, dtype=float), idx.shape)
        self.var[idx] += self.cfg.drift_sigma**2

    @property
    def rate(self) -> np.ndarray:
        """Estimated removal rates [mm per pass at the reference process], (N,)."""
        return np.exp(self.log_m)

    @property
    def rel_sd(self) -> np.ndarray:
        """Their relative standard deviations [-], (N,)."""
        return np.sqrt(self.var)
