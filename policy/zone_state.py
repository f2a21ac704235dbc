"""The decision maker's state of a zone, built from what the cell measures: one code for MDP and cell.

``obs="paper"`` is the paper's literal state (H/H0, Ha/Ha0, Ma/M0): target, measured zone-mean
thickness and the removal rate observed so far. ``obs="gauge"`` (the default) appends what the
gauge has read of the zone's points, filtered over the passes (models.point_filter), and what
the cell knows of its paper and its removal rate:
    low/O0, high/O0        lowest and highest estimated point offset from the zone mean
    low_sd/O0, high_sd/O0  their standard deviations (how well the gauge knows them)
    usage/U0               the paper's usage time
    passes/P0              passes since the rate estimate started
    rate/M0, rate_sd/S0    the removal rate filtered from the measured removals with the
                           catalogue's wear prediction between passes (models.rate_filter), and
                           its relative standard deviation
with O0 = 10 um, U0 = 300 s, P0 = 10, S0 = 0.1. A zone's lowest gauge point lies about 10 um
below its mean at the end of a zone, and the cell's stop rule judges every point, so the mean
alone cannot tell a finishing pass how far it may go; and Ma, an average that starts at the
catalogue nominal and lags the paper's wear, lies 7-13 % above the paper's true rate on
average at the 5th to 8th passes of the test tasks (rms 10-14 %), the filtered rate within 1 %
(rms 4 %; model-based controller's zones, 200 a task). The zone MDP (policy.env) and
the cell's decision bridge (cell.decision_bridge) both build their observations with
``ZoneState``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from models.errors import ConfigError
from models.point_filter import PointFilter, PointFilterConfig
from models.rate_filter import RateFilter, RateFilterConfig

OBS_MODES = ("gauge", "paper")
"""Allowed observation modes (module docstring)."""
GAUGE_FEATURES = (
    "H/H0",
    "Ha/Ha0",
    "Ma/M0",
    "low/O0",
    "high/O0",
    "low_sd/O0",
    "high_sd/O0",
    "usage/U0",
    "passes/P0",
    "rate/M0",
    "rate_sd/S0",
)
"""Columns of a ``gauge`` observation; a ``paper`` observation is the first three."""
OFFSET0_MM = 0.01
"""Normaliser O0 of the point offsets and their standard deviations [mm]."""
USAGE0_S = 300.0
"""Normaliser U0 of the paper's usage time [s]."""
PASSES0 = 10.0
"""Normaliser P0 of the passes since the rate estimate started."""
RATE_SD0 = 0.1
"""Normaliser S0 of the filtered rate's relative standard deviation."""


def obs_dim(mode: str) -> int:
    """Width of an observation of ``mode``."""
    if mode not in OBS_MODES:
        raise ConfigError(f"obs = {mode!r} is unknown; known: {', '.join(OBS_MODES)}")
    return 3 if mode == "paper" else len(GAUGE_FEATURES)


@dataclass(frozen=True)
class ZoneStateConfig:
    """How observations are built and normalised.

    Attributes:
        obs: Observation mode, one of ``OBS_MODES``.
        h0_mm: Normaliser of the target H [mm].
        ha0_mm: Normaliser of the measured thickness Ha [mm].
        point_filter: Settings of the per-point filter.
        rate_filter: Settings of the rate filter.
    """

    obs: str = "gauge"
    h0_mm: float = 1.0
    ha0_mm: float = 2.0
    point_filter: PointFilterConfig = field(default_factory=PointFilterConfig)
    rate_filter: RateFilterConfig = field(default_factory=RateFilterConfig)

    def __post_init__(self) -> None:
        obs_dim(self.obs)


def fold_offsets(obs: np.ndarray, bound: float, ha0_mm: float) -> np.ndarray:
    """A ``gauge`` observation with its point offsets held within +-``bound`` x O0, the lowest
    point's margin to target kept.

    A lowest offset below ``-bound`` is shown at the bound and the zone mean Ha lowered by the
    rest, so that mean + lowest offset (the point the stop rule and the over-grinding penalty
    judge first) reads as before; a highest offset above ``bound`` is shown at the bound (the
    stop rule still reads every point). For a decision maker that has only met offsets within
    the bound: its state then lies where it was trained, and it errs towards a shallower pass.

    Args:
        obs: Observations (N, len(GAUGE_FEATURES)).
        bound: Largest offset magnitude shown [O0 = ``OFFSET0_MM``].
        ha0_mm: Normaliser of Ha in these observations [mm].

    Returns:
        A new array (N, len(GAUGE_FEATURES)), float32.
    """
    out = np.array(obs, dtype=np.float32)
    if out.ndim != 2 or out.shape[1] != len(GAUGE_FEATURES):
        raise ConfigError(f"fold_offsets needs gauge observations (N, {len(GAUGE_FEATURES)}), got {out.shape}")
    ha, low, high = GAUGE_FEATURES.index("Ha/Ha0"), GAUGE_FEATURES.index("low/O0"), GAUGE_FEATURES.index("high/O0")
    shown = np.maximum(out[:, low], -bound)
    out[:, ha] -= (shown - out[:, low]) * (OFFSET0_MM / ha0_mm)
    out[:, low] = shown
    out[:, high] = np.minimum(out[:, high], bound)
    return out


class ZoneState:
    """Observations of N zones of P gauge points each, from their readings after every pass.

    Args:
        num_zones: Zones N.
        num_points: Gauge points P per zone.
        config: Observation settings.
        m0_mm: Normaliser M0 of the removal rate Ma [mm per pass at the reference point].
    """

    def __init__(self, num_zones: int, num_points: int, config: ZoneStateConfig, m0_mm: float) -> None:
        self.cfg = config
        self.dim = obs_dim(config.obs)
        self.m0 = float(m0_mm)
        self.filter = PointFilter(num_zones, num_points, config.point_filter)
        removal_sigma = np.sqrt(2.0 / num_points) * config.point_filter.gauge_sigma_mm
        self.rate = RateFilter(num_zones, removal_sigma, config.rate_filter)
        self.meas = np.zeros(num_zones)
        """Measured zone-mean thickness: the mean of the latest readings [mm], (N,)."""
        self.passes = np.zeros(num_zones)
        """Passes since each zone's rate estimate started, (N,)."""

    def start(self, readings, nominal_mm, rows=None) -> None:
        """Begin zones from their first readings (N', P) [mm] (all zones if ``rows`` is None).

        Args:
            readings: The zones' first gauge readings [mm].
            nominal_mm: The catalogue's nominal removal rate of their papers (N',) [mm/pass].
            rows: Zones to begin (all if None).
        """
        idx = self._idx(rows)
        r = np.asarray(readings, dtype=float).reshape(idx.size, self.filter.p)
        self.filter.start(r, idx)
        self.meas[idx] = r.mean(axis=1)
        self.restart_rate(nominal_mm, idx)

    def after_pass(self, readings, ratio, delta_log_cap, planned=None, rows=None) -> np.ndarray:
        """Take the readings (N', P) [mm] made after a pass; returns the measured removal (N',) [mm].

        Args:
            readings: Gauge readings after the pass [mm].
            ratio: The pass's removal per unit rate D(x) / D(x_ref) (N',) [-] (models.rate_filter).
            delta_log_cap: The paper's predicted log capability change over the pass (N',) [-].
            planned: Planned removal per point relative to the pass's mean depth (N', P); None
                for a uniform pass (models.point_filter).
            rows: Zones the pass was made on (all if None).
        """
        idx = self._idx(rows)
        r = np.asarray(readings, dtype=float).reshape(idx.size, self.filter.p)
        removed = self.meas[idx] - r.mean(axis=1)
        self.filter.after_pass(r, removed, planned, idx)
        self.rate.after_pass(removed, ratio, delta_log_cap, idx)
        self.meas[idx] = r.mean(axis=1)
        self.passes[idx] += 1.0
        return removed

    def restart_rate(self, nominal_mm, rows=None) -> None:
        """The rate estimate of zones ``rows`` starts again at ``nominal_mm`` [mm/pass] (a new paper)."""
        idx = self._idx(rows)
        self.passes[idx] = 0.0
        self.rate.start(nominal_mm, idx)

    def _idx(self, rows) -> np.ndarray:
        return np.arange(self.meas.size) if rows is None else np.atleast_1d(np.asarray(rows, dtype=np.intp))

    def point_deviation(self, target_mm) -> np.ndarray:
        """Estimated deviation of every gauge point from the target [mm], (N, P): mean + offset - H."""
        return (self.meas - np.asarray(target_mm, dtype=float))[:, None] + self.filter.offset

    def observe(self, target_mm, ma_mm, usage_s) -> np.ndarray:
        """Observations (N, dim) float32.

        Args:
            target_mm: Target H of each zone [mm], (N,).
            ma_mm: Observed removal rate Ma [mm per pass at the reference point], (N,).
            usage_s: Usage time of each zone's paper [s], (N,).
        """
        c = self.cfg
        n = self.meas.size
        cols = [
            np.broadcast_to(np.asarray(target_mm, dtype=float), (n,)) / c.h0_mm,
            self.meas / c.ha0_mm,
            np.broadcast_to(np.asarray(ma_mm, dtype=float), (n,)) / self.m0,
        ]
        if c.obs == "gauge":
            low, low_sd, high, high_sd = self.filter.extremes()
            usage = np.broadcast_to(np.asarray(usage_s, dtype=float), (n,))
            cols += [low / OFFSET0_MM, high / OFFSET0_MM, low_sd / OFFSET0_MM, high_sd / OFFSET0_MM]
            cols += [usage / USAGE0_S, self.passes / PASSES0, self.rate.rate / self.m0, self.rate.rel_sd / RATE_SD0]
        return np.stack(cols, axis=1).astype(np.float32)
