"""Zone-average depth of one raster pass as a function of (F, Rs, Ms): the MDP's fast path.

The depth is the same stroke integral the cell applies per vertex (models.removal), only
averaged over the raster's line spacing s:
    depth(F, Rs, Ms) = k * V'(F, a, Rs, Ms) / s,  V' = (1 / Ms) * integral (p/1MPa)^a |v| dA.
It is tabulated once per disc, curvature and line spacing on a grid of forces and pressure
exponents with StrokeTable at the reference speeds (Rs_ref, Ms_ref) and scaled by
(Rs / Rs_ref) * (Ms_ref / Ms). The scaling neglects the feed's share of the sliding speed
(|omega r + v_f| vs omega r: under 0.2 % over the action ranges; tested against the direct
integral) and the interpolation error is under 0.1 % (tested).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from models.footprint import DiscGeometry, contact_footprint
from models.process import FORCE_RANGE_N
from models.removal import StrokeTable

RS_REF_RPM = 350.0
"""Reference spindle speed of the table [rpm]."""
MS_REF_MM_S = 6.0
"""Reference feed speed of the table [mm/s]."""
EXPONENT_GRID = np.round(np.arange(0.40, 1.2001, 0.05), 4)
"""Pressure exponents the table holds [-]."""


@lru_cache(maxsize=32)
def _volume_table(disc: DiscGeometry, kappa_feed: float, kappa_cross: float, nf: int) -> tuple:
    forces = np.geomspace(FORCE_RANGE_N[0] * 0.9, FORCE_RANGE_N[1] * 1.1, nf)
    vol = np.empty((nf, EXPONENT_GRID.size))
    for i, f in enumerate(forces):
        fp = contact_footprint(f, disc, kappa_feed, kappa_cross)
        for j, a in enumerate(EXPONENT_GRID):
            t = StrokeTable.build(fp, 1.0, float(a), RS_REF_RPM, MS_REF_MM_S)
            vol[i, j] = t.volume_rate_mm3_s / MS_REF_MM_S
    return np.log(forces), np.log(vol)


class ZonePassModel:
    """Tabulated zone-average pass depth for unit removal coefficient; vectorised over envs."""

    def __init__(
        self,
        line_spacing_mm: float,
        disc: DiscGeometry | None = None,
        curvature_feed_1_mm: float = 0.0,
        curvature_cross_1_mm: float = 0.0,
        n_forces: int = 41,
    ) -> None:
        """Build (or fetch from cache) the table.

        Args:
            line_spacing_mm: Raster line spacing s [mm].
            disc: Disc geometry; default 50 mm at 34 degrees.
            curvature_feed_1_mm: Surface curvature along the lines [1/mm].
            curvature_cross_1_mm: Surface curvature across the lines [1/mm].
            n_forces: Force grid size (log-spaced over the force range).
        """
        self.disc = disc or DiscGeometry()
        self.line_spacing_mm = float(line_spacing_mm)
        self._logf, self._logv = _volume_table(
            self.disc, float(curvature_feed_1_mm), float(curvature_cross_1_mm), n_forces
        )
        self._dlogf = self._logf[1] - self._logf[0]
        self._da = EXPONENT_GRID[1] - EXPONENT_GRID[0]

    def volume_per_mm(self, force_n, exponent) -> np.ndarray:
        """V'(F, a) at the reference speeds [mm^3 per mm of travel per unit k]; log-bilinear."""
        fi = (np.log(np.asarray(force_n, dtype=float)) - self._logf[0]) / self._dlogf
        ai = (np.asarray(exponent, dtype=float) - EXPONENT_GRID[0]) / self._da
        i = np.clip(np.floor(fi).astype(np.intp), 0, self._logf.size - 2)
        j = np.clip(np.floor(ai).astype(np.intp), 0, EXPONENT_GRID.size - 2)
        ti, tj = fi - i, ai - j
        v = self._logv
        lo = v[i, j] + tj * (v[i, j + 1] - v[i, j])
        hi = v[i + 1, j] + tj * (v[i + 1, j + 1] - v[i + 1, j])
        return np.exp(lo + ti * (hi - lo))

    def depth_mm(self, k, force_n, spindle_rpm, feed_mm_s, exponent) -> np.ndarray:
        """Zone-average depth of one pass [mm].

        Args:
            k: Effective removal coefficient [mm per mm slid at 1 MPa]; array-like.
            force_n: Contact force [N]; array-like.
            spindle_rpm: Spindle speed [rpm]; array-like.
            feed_mm_s: Feed speed [mm/s]; array-like.
            exponent: Pressure exponent a [-]; array-like.

        Returns:
            Mean depth over the zone [mm], broadcast over the inputs.
        """
        scale = (np.asarray(spindle_rpm) / RS_REF_RPM) * (MS_REF_MM_S / np.asarray(feed_mm_s))
        return np.asarray(k) * self.volume_per_mm(force_n, exponent) * scale / self.line_spacing_mm
