"""Preston removal over a footprint, integrated along a straight stroke of the tool.

The removal law (one function, used by the cell's per-vertex field and the zone MDP alike):
    dh/dt = k * (p / 1 MPa)^a * v                                       (Preston, 1927)
with k the effective removal coefficient [mm per mm slid], p the contact pressure [MPa],
v the sliding speed [mm/s] and a the pressure exponent (a = 1 is Preston's linear law;
fine grits are sub-linear, De Pellegrin et al., Wear 266, 2009).

Stroke integral: when the TCP moves at feed speed v_f from s = 0 to s = L along +u, a surface
point at (u, w) in the stroke frame loses
    dh(u, w) = C(u, w) - C(u - L, w),   C(x, w) = (1 / v_f) * integral_{-inf}^{x} rate(x', w) dx'
which is exact for constant parameters over the stroke, so the cell can integrate any number
of control periods in one update without time-stepping error. The zone-average depth of a
raster pass with line spacing s is  V' / s  with  V' = (1 / v_f) * integral rate dA  the
removed volume per mm of travel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.footprint import Footprint


def preston_rate(k, pressure_mpa, speed_mm_s, exponent):
    """Removal rate of the generalised Preston law [mm/s].

    Args:
        k: Effective removal coefficient [mm per mm slid at 1 MPa]; scalar or array.
        pressure_mpa: Contact pressure [MPa]; array-like, >= 0.
        speed_mm_s: Sliding speed [mm/s]; array-like, >= 0.
        exponent: Pressure exponent a [-]; 1 gives Preston's linear law.

    Returns:
        dh/dt [mm/s], broadcast over the inputs.
    """
    p = np.asarray(pressure_mpa, dtype=float)
    return np.asarray(k) * np.power(p, exponent) * np.asarray(speed_mm_s, dtype=float)


@dataclass(frozen=True)
class StrokeTable:
    """Cumulative removal table of one footprint at fixed parameters.

    Attributes:
        u_edges_mm: Cell edges along the feed [mm], shape (Nu + 1,).
        w_mm: Column centres across the feed [mm], shape (Nw,).
        cumulative_mm: C at the edges [mm], shape (Nu + 1, Nw); C[0] = 0, C[-1] = line profile.
        feed_mm_s: Feed speed the table was built for [mm/s].
        volume_rate_mm3_s: Removed volume per second while moving [mm^3/s].
    """

    u_edges_mm: np.ndarray
    w_mm: np.ndarray
    cumulative_mm: np.ndarray
    feed_mm_s: float
    volume_rate_mm3_s: float

    @classmethod
    def build(
        cls, footprint: Footprint, k: float, exponent: float, spindle_rpm: float, feed_mm_s: float
    ) -> StrokeTable:
        """Integrate the removal rate of ``footprint`` along the feed.

        Args:
            footprint: Contact pressure distribution.
            k: Effective removal coefficient [mm per mm slid at 1 MPa].
            exponent: Pressure exponent a [-].
            spindle_rpm: Spindle speed [rpm].
            feed_mm_s: Feed speed along +u [mm/s], > 0.

        Returns:
            The stroke table.
        """
        if not feed_mm_s > 0:
            raise ValueError(f"feed_mm_s = {feed_mm_s!r} must be > 0 for a stroke")
        rate = preston_rate(k, footprint.pressure_mpa, footprint.sliding_speed(spindle_rpm, feed_mm_s), exponent)
        du = float(footprint.u_mm[1] - footprint.u_mm[0])
        dw = float(footprint.w_mm[1] - footprint.w_mm[0])
        cum = np.zeros((rate.shape[0] + 1, rate.shape[1]))
        np.cumsum(rate * (du / feed_mm_s), axis=0, out=cum[1:])
        edges = np.concatenate([footprint.u_mm - 0.5 * du, [footprint.u_mm[-1] + 0.5 * du]])
        vol = float(rate.sum() * du * dw)
        return cls(edges, footprint.w_mm.copy(), cum, float(feed_mm_s), vol)

    @property
    def line_profile_mm(self) -> np.ndarray:
        """Depth left by one full line at each column across the feed [mm], shape (Nw,)."""
        return self.cumulative_mm[-1]

    def zone_depth_mm(self, line_spacing_mm: float) -> float:
        """Mean depth of a raster pass with the given line spacing [mm]."""
        return self.volume_rate_mm3_s / (self.feed_mm_s * line_spacing_mm)

    def stroke_depth(self, u_mm: np.ndarray, w_mm: np.ndarray, length_mm: float) -> np.ndarray:
        """Depth removed at stroke-frame points by a stroke of ``length_mm`` [mm].

        Args:
            u_mm: Point coordinates along the stroke, from its start [mm], shape (M,).
            w_mm: Point coordinates across the stroke [mm], shape (M,).
            length_mm: Stroke length L >= 0 [mm].

        Returns:
            C(u, w) - C(u - L, w) [mm], shape (M,).
        """
        iw, tw, inside = self.column_weights(w_mm)
        u = np.asarray(u_mm, dtype=float)
        m = u.size
        both = np.empty(2 * m)  # C at u and at u - L in one pass: half the numpy calls
        both[:m] = u
        np.subtract(u, length_mm, out=both[m:])
        c = self.cumulative_at(both, np.concatenate([iw, iw]), np.concatenate([tw, tw]))
        return np.where(inside, c[:m] - c[m:], 0.0)

    def column_weights(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interpolation across the feed for points at ``w`` [mm]: column, weight, inside mask.

        Points keep their w along a straight stroke, so a caller stepping along one line can
        compute these once (see models.field.StrokeLine).
        """
        ww = self.w_mm
        fw = (np.asarray(w, dtype=float) - ww[0]) / (ww[1] - ww[0])
        # np.minimum/np.maximum rather than np.clip: the same values without clip's Python layers
        iw = np.minimum(np.maximum(np.floor(fw).astype(np.intp), 0), ww.size - 2)
        tw = np.minimum(np.maximum(fw - iw, 0.0), 1.0)
        # columns beyond the table are zero: the footprint grid has a zero margin
        return iw, tw, (fw > -1.0) & (fw < ww.size)

    def cumulative_at(self, u: np.ndarray, iw: np.ndarray, tw: np.ndarray) -> np.ndarray:
        """C(u, w) for points with precomputed column weights: linear in u and in w."""
        e, c = self.u_edges_mm, self.cumulative_mm
        nu = e.size - 1
        fu = np.minimum(np.maximum((u - e[0]) * (1.0 / (e[1] - e[0])), 0.0), nu)
        iu = np.minimum(fu.astype(np.intp), nu - 1)
        tu = fu - iu
        flat = c.ravel()
        k = iu * c.shape[1] + iw
        c00, c01 = flat[k], flat[k + 1]
        k += c.shape[1]
        left = c00 + tu * (flat[k] - c00)
        right = c01 + tu * (flat[k + 1] - c01)
        return left + tw * (right - left)
