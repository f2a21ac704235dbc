"""Seeded percentile-bootstrap confidence intervals for the report's per-seed figures.

The interval of a statistic s of a sample x_1..x_n is the (alpha/2, 1 - alpha/2) quantile pair
of s over ``n_boot`` resamples drawn with replacement (Efron and Tibshirani 1993, ch. 13,
percentile method). The resamples come from ``numpy.random.default_rng(seed)``, so an
interval is reproducible from its seed. With fewer than two values there is nothing to
resample and the interval is undefined (NaN bounds).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from models.errors import ConfigError


class Interval(NamedTuple):
    """A point estimate with its confidence bounds."""

    estimate: float
    low: float
    high: float

    def format(self, fmt: str = ".4f", scale: float = 1.0) -> str:
        """``"est [low, high]"`` with each value times ``scale``; the bounds as ``n/a`` if undefined."""
        est = format(self.estimate * scale, fmt)
        if not (np.isfinite(self.low) and np.isfinite(self.high)):
            return f"{est} [n/a]"
        return f"{est} [{format(self.low * scale, fmt)}, {format(self.high * scale, fmt)}]"


def bootstrap_ci(
    values,
    statistic: Callable[[np.ndarray], np.ndarray] | None = None,
    confidence: float = 0.95,
    n_boot: int = 10_000,
    seed: int = 0,
) -> Interval:
    """Percentile-bootstrap confidence interval of a statistic of a 1-D sample.

    Args:
        values: Sample, array-like of shape (n,); NaNs are dropped.
        statistic: Maps resamples of shape (B, n) to B values along axis 1; the mean if None.
        confidence: Coverage of the interval, in (0, 1).
        n_boot: Number of resamples B.
        seed: Seed of the resampling.

    Returns:
        ``Interval(statistic of the sample, low, high)``; NaN bounds for fewer than 2 values.
    """
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence = {confidence!r} is out of range; allowed (0, 1)")
    if n_boot < 1:
        raise ConfigError(f"n_boot = {n_boot!r} must be >= 1")
    stat = statistic or (lambda a: a.mean(axis=1))
    if x.size == 0:
        return Interval(float("nan"), float("nan"), float("nan"))
    est = float(stat(x[None, :])[0])
    if x.size < 2:
        return Interval(est, float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(int(n_boot), x.size))
    boot = np.asarray(stat(x[idx]), dtype=float)
    alpha = 1.0 - confidence
    low, high = np.quantile(boot, [alpha / 2.0, 1.0 - alpha / 2.0])
    return Interval(est, float(low), float(high))
