"""Process parameters of one grinding pass: contact force, spindle speed and feed speed."""

from __future__ import annotations

from dataclasses import dataclass

from models.errors import check_range

FORCE_RANGE_N = (15.0, 65.0)
"""Contact force range of the force actuator [N] (paper Tables 4 and 6)."""
SPINDLE_RANGE_RPM = (100.0, 600.0)
"""Spindle speed range [rpm]."""
FEED_RANGE_MM_S = (2.0, 10.0)
"""Robot feed speed range along a raster line [mm/s]."""
GRIT_RANGE = (180, 800)
"""FEPA P grit sizes the catalogue may hold."""
USAGE_RANGE_S = (0.0, 3600.0)
"""Sandpaper usage time a state may carry [s] (tasks draw from 3-90 s, paper Table 6)."""
THICKNESS_RANGE_MM = (0.0, 10.0)
"""Coating thickness a field may hold [mm] (tasks use 0.6-4 mm)."""
TARGET_RANGE_MM = (0.2, 3.0)
"""Target residual thickness a task may ask for [mm] (paper: 0.35-2.2 mm)."""
BAND_MM = 0.05
"""Tolerance band: a point is in band when 0 <= residual - target <= BAND_MM [mm]."""


@dataclass(frozen=True)
class ProcessParams:
    """One pass's process parameters, validated on construction.

    Attributes:
        force_n: Commanded normal contact force [N], 15-65.
        spindle_rpm: Spindle speed [rpm], 100-600.
        feed_mm_s: Robot feed speed along the raster line [mm/s], 2-10.
    """

    force_n: float
    spindle_rpm: float
    feed_mm_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "force_n", check_range("force_n", self.force_n, *FORCE_RANGE_N, "N"))
        object.__setattr__(self, "spindle_rpm", check_range("spindle_rpm", self.spindle_rpm, *SPINDLE_RANGE_RPM, "rpm"))
        object.__setattr__(self, "feed_mm_s", check_range("feed_mm_s", self.feed_mm_s, *FEED_RANGE_MM_S, "mm/s"))
