"""Diverging colour map of residual - target centred on the tolerance band, and its colour bar."""

from __future__ import annotations

import numpy as np

from models.process import BAND_MM

OVERGROUND_RGB = (
    (-0.10, (110, 0, 0)),
    (-1e-9, (235, 25, 25)),
)
"""Control points (deviation [mm], RGB) below zero: saturated red, darker the deeper."""
OVER_TARGET_RGB = (
    (BAND_MM, (150, 195, 245)),
    (0.15, (60, 120, 225)),
    (0.50, (20, 40, 170)),
    (1.50, (10, 15, 90)),
)
"""Control points above the band: light to dark blue with the allowance still to remove."""
BAND_EDGE_RGB = (120, 205, 120)
"""Colour at the band's edges (0 and BAND_MM): green."""
NEUTRAL_RGB = (238, 248, 238)
"""Colour at the band's centre: near-white, the neutral of the map."""
UNCOATED_RGB = (150, 150, 150)
"""Colour of vertices without a target (outside every coated region)."""
BAR_RANGE_MM = (-0.10, 0.30)
"""Deviation range the colour bar spans [mm]."""
LUT_STEP_MM = 1e-4
"""Bin width of the look-up table the live heatmap uses [mm] (0.1 um)."""
LUT_RANGE_MM = (-0.2, 1.6)
"""Deviations the look-up table resolves; outside it the map is flat anyway [mm]."""
_SRGB_TO_LINEAR = np.rint(
    255 * np.where((c := np.arange(256) / 255) <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
).astype(np.uint8)
"""Lookup table from sRGB bytes to linear bytes (glTF vertex colours are linear)."""


def _ramp(d: np.ndarray, points: tuple) -> np.ndarray:
    """Piecewise-linear RGB over control points, clamped at both ends, (N, 3) float."""
    xs = np.array([p[0] for p in points])
    cs = np.array([p[1] for p in points], dtype=float)
    return np.stack([np.interp(d, xs, cs[:, c]) for c in range(3)], axis=-1)


def deviation_rgb(deviation_mm, band_mm: float = BAND_MM) -> np.ndarray:
    """Colour per deviation d = residual - target.

    d < 0 (over-ground) is saturated red, darkening to deep red at -0.1 mm; d in [0, band] is
    green at the edges and near-white at the band centre; d > band is blue, darker with the
    coating still to remove. NaN (no target) is grey. The jump at d = 0 is deliberate: a point
    just below target never looks like one in band.

    Args:
        deviation_mm: Residual - target per vertex [mm], any shape.
        band_mm: Width of the tolerance band [mm].

    Returns:
        uint8 RGB, shape ``deviation_mm.shape + (3,)``.
    """
    d = np.asarray(deviation_mm, dtype=float)
    flat = d.ravel()
    out = np.empty((flat.size, 3))
    out[:] = UNCOATED_RGB
    finite = np.isfinite(flat)
    below = finite & (flat < 0.0)
    above = finite & (flat > band_mm)
    inside = finite & ~below & ~above
    out[below] = _ramp(flat[below], OVERGROUND_RGB)
    shift = BAND_MM - band_mm  # keep the blue ramp anchored at the band's upper edge
    out[above] = _ramp(flat[above] + shift, OVER_TARGET_RGB)
    half = 0.5 * band_mm
    w = np.abs(flat[inside] - half) / half if half > 0 else np.zeros(int(inside.sum()))
    out[inside] = (1.0 - w)[:, None] * np.array(NEUTRAL_RGB) + w[:, None] * np.array(BAND_EDGE_RGB)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8).reshape((*d.shape, 3))


def colour_bar_html(band_mm: float = BAND_MM, samples: int = 81) -> str:
    """A horizontal colour bar with tick labels in mm, as HTML for the GUI panel.

    Args:
        band_mm: Width of the tolerance band [mm].
        samples: Gradient stops along the bar.

    Returns:
        HTML of the bar, its ticks and a one-line legend.
    """
    lo, hi = BAR_RANGE_MM
    d = np.linspace(lo, hi, samples)
    d = np.sort(np.concatenate([d, [-1e-6, 0.0, band_mm]]))
    rgb = deviation_rgb(d, band_mm)
    stops = ", ".join(f"rgb({r},{g},{b}) {100 * (x - lo) / (hi - lo):.2f}%" for x, (r, g, b) in zip(d, rgb))
    ticks = []
    for t in (-0.1, 0.0, band_mm, 0.1, 0.2, 0.3):
        pos = 100 * (t - lo) / (hi - lo)
        shift = "0%" if pos <= 0 else "-100%" if pos >= 100 else "-50%"
        ticks.append(f'<span style="position:absolute;left:{pos:.1f}%;transform:translateX({shift})">{t:g}</span>')
    return (
        '<div style="font-size:0.75em;padding:0 0.6em">'
        "<div><b>residual - target [mm]</b></div>"
        f'<div style="height:14px;border:1px solid #888;background:linear-gradient(to right, {stops})"></div>'
        f'<div style="position:relative;height:1.3em">{"".join(ticks)}</div>'
        f"<div>red: over-ground (&lt; 0) · green/white: in band [0, {band_mm:g}] · blue: above band</div>"
        "</div>"
    )


class DeviationLut:
    """deviation_rgb tabulated in LUT_STEP_MM bins, as linear RGBA bytes for a GLB colour buffer.

    Bin k holds the colour of its midpoint, and 0 and the band edge are bin edges, so the
    jump at 0 is kept exactly (0 is in band, anything below is red); the one difference from
    deviation_rgb is d exactly at the band's upper edge, shown as just above it.
    A look-up of 100k deviations takes well under a millisecond, against about 25 ms for
    deviation_rgb.

    Args:
        band_mm: Width of the tolerance band [mm].
    """

    def __init__(self, band_mm: float = BAND_MM) -> None:
        lo, hi = LUT_RANGE_MM
        self._offset = round(-lo / LUT_STEP_MM)
        n = round((hi - lo) / LUT_STEP_MM)
        mids = (np.arange(n) - self._offset + 0.5) * LUT_STEP_MM
        rgb = np.vstack([deviation_rgb(mids, band_mm), np.array([UNCOATED_RGB], dtype=np.uint8)])
        self.table = np.full((n + 1, 4), 255, dtype=np.uint8)
        self.table[:, :3] = _SRGB_TO_LINEAR[rgb]
        self._last = n - 1

    def linear_rgba(self, deviation_mm) -> np.ndarray:
        """Linear RGBA bytes per deviation [mm], (N, 4); NaN maps to the uncoated grey."""
        d = np.asarray(deviation_mm, dtype=float).ravel()
        finite = np.isfinite(d)
        x = np.clip(np.where(finite, d, 0.0), LUT_RANGE_MM[0], LUT_RANGE_MM[1])
        k = np.minimum((x * (1.0 / LUT_STEP_MM) + self._offset).astype(np.int64), self._last)
        k[~finite] = self._last + 1
        return np.take(self.table, k, axis=0)
