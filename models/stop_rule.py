"""When a zone is done: the cell's stop rule on its gauge readings, shared by the cell and the zone MDP.

``"all_points"`` (a process engineer's rule) judges every reading d = reading - target:
  * over-ground: a reading below the target (another pass could only deepen it);
  * in band: every reading in [0, band]; with a guard g, readings in band but within g of its
    top still ask for one more light pass, unless the lowest is within g of the target (the
    pass would take it below). A guard of twice the gauge noise, as conformance testing reduces
    a tolerance by the measurement's expanded uncertainty (ISO 14253-1): a zone whose readings
    only just fit the band leaves the points between them above it;
  * held: the lowest reading is within g of the target while another still reads above the
    band. The zone's points spread wider than the band allows, and a pass of uniform depth
    cannot bring its high points down without taking the lowest below the target, so the zone
    is stopped with those points above the band (for a local repair) rather than over-ground,
    the worst outcome. Points spread that wide as the coat's unevenness and each pass's
    per-point variation add up over a thick allowance: on the envelope task set
    (policy.tasks), in the zone MDP without a guard, 63 of the model-based controller's 72
    over-ground zones in 9600 had points spread over 40 um.
``"mean"`` (the paper's rule) ends a zone when the measured mean lies in the band (in band) or
below the target (over-ground); it never holds.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from models.errors import ConfigError

STOP_RULES = ("all_points", "mean")
"""Allowed stop rules (module docstring)."""


class ZoneEnd(NamedTuple):
    """Whether each zone is done, and how: at most one of the three is true per zone."""

    in_band: np.ndarray
    """Every reading in band (success)."""
    over: np.ndarray
    """A reading (or, by the mean rule, the mean) below the target."""
    held: np.ndarray
    """Stopped with its lowest reading near the target and another above the band."""

    @property
    def done(self) -> np.ndarray:
        """The zone ends after this pass."""
        return self.in_band | self.over | self.held


def zone_end(dev_mm, band_mm: float, guard_mm: float, rule: str = "all_points") -> ZoneEnd:
    """The stop rule on zones' readings less their target (module docstring).

    Args:
        dev_mm: Gauge readings minus the target [mm], shape (N, P) (or (P,) for one zone).
        band_mm: Tolerance band above the target [mm].
        guard_mm: Guard g [mm]; 0 turns off the top guard and the held stop.
        rule: One of ``STOP_RULES``.

    Returns:
        ``ZoneEnd`` of arrays of shape (N,) (0-d for one zone).
    """
    if rule not in STOP_RULES:
        raise ConfigError(f"stop_rule = {rule!r}; allowed: {', '.join(STOP_RULES)}")
    d = np.asarray(dev_mm, dtype=float)
    if rule == "mean":
        mean = d.mean(axis=-1)
        return ZoneEnd((mean >= 0.0) & (mean <= band_mm), mean < 0.0, np.zeros(mean.shape, bool))
    low, high = d.min(axis=-1), d.max(axis=-1)
    over = low < 0.0
    near = low < guard_mm  # the lowest reading is within the guard of the target
    in_band = ~over & (high <= band_mm) & ((high <= band_mm - guard_mm) | near)
    held = ~over & near & (high > band_mm)
    return ZoneEnd(in_band, over, held)
