"""Calibration table: per-pass zone depth over the action ranges for every coating and grit."""

from __future__ import annotations

import numpy as np

from models.catalogue import Catalogue, default_catalogue
from models.process import FEED_RANGE_MM_S, FORCE_RANGE_N, SPINDLE_RANGE_RPM
from models.sandpaper import SandpaperState
from models.zone_pass import ZonePassModel

HARDEST = (FORCE_RANGE_N[1], SPINDLE_RANGE_RPM[1], FEED_RANGE_MM_S[0])
"""The hardest setting (force, spindle speed, feed): most force and speed, slowest feed."""


def _pass_law(cat: Catalogue, coating: str, grit: int, usage_s: float) -> tuple[float, float, float]:
    """(capability, effective removal coefficient, pressure exponent) of a pair on paper used ``usage_s``."""
    cap = SandpaperState.used(grit, usage_s).capability(cat.sandpaper(grit), cat.coating(coating))
    return cap, cat.preston_k(coating, grit) * cap, cat.pressure_exponent(coating, grit)


def calibration_rows(
    catalogue: Catalogue | None = None, line_spacing_mm: float = 12.0, usage_s: float = 30.0
) -> list[dict]:
    """Per-pass depth of each coating/grit pair at the gentlest, reference and hardest settings.

    Args:
        catalogue: Catalogue; the shipped one when None.
        line_spacing_mm: Raster line spacing [mm].
        usage_s: Usage time of the paper, for its capability [s].

    Returns:
        One dict per pair: coating, grit, capability, min/ref/max depth [mm].
    """
    cat = catalogue or default_catalogue()
    zone = ZonePassModel(line_spacing_mm)
    gentle = (FORCE_RANGE_N[0], SPINDLE_RANGE_RPM[0], FEED_RANGE_MM_S[1])
    rows = []
    for name in sorted(cat.coatings):
        for grit in sorted(cat.sandpapers):
            cap, k, a = _pass_law(cat, name, grit, usage_s)
            rows.append(
                {
                    "coating": name,
                    "grit": grit,
                    "capability": cap,
                    "min_mm": float(zone.depth_mm(k, *gentle, a)),
                    "ref_mm": float(zone.depth_mm(k, 40.0, 350.0, 6.0, a)),
                    "max_mm": float(zone.depth_mm(k, *HARDEST, a)),
                }
            )
    return rows


def max_pass_depth_mm(
    catalogue: Catalogue, coating: str, grit: int, usage_s: float, line_spacing_mm: float = 12.0
) -> float:
    """Nominal depth of one pass at the hardest setting on paper used for ``usage_s`` [mm].

    The most a pass can take off a zone of this coating and grit by the catalogue; a task
    whose allowance needs many times this cannot be finished in a zone's pass limit.
    """
    _, k, a = _pass_law(catalogue, coating, grit, usage_s)
    return float(ZonePassModel(line_spacing_mm).depth_mm(k, *HARDEST, a))


def format_calibration(rows: list[dict]) -> str:
    """Markdown table of calibration_rows."""
    lines = [
        "| coating | grit | capability | min pass [um] | reference pass [um] | max pass [um] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['coating']} | P{r['grit']} | {r['capability']:.2f} | {1e3 * r['min_mm']:.1f} | "
            f"{1e3 * r['ref_mm']:.1f} | {1e3 * r['max_mm']:.0f} |"
        )
    mins = np.array([r["min_mm"] for r in rows])
    maxs = np.array([r["max_mm"] for r in rows])
    lines.append("")
    lines.append(f"range over all pairs: {1e3 * mins.min():.1f} um to {maxs.max():.2f} mm per pass")
    return "\n".join(lines)
