"""Contact footprint of a tilted sanding disc on a compliant pad: Winkler pressure and sliding speed.

Geometry (all in the surface's tangent plane at the tool contact point, TCP):
    u [mm] along the feed direction, which is also the tilt direction; w [mm] across it.
    The disc (radius R) is tilted by alpha about the w axis, so only the rim region on the
    low side presses into the work. A point of the disc at in-plane coordinates
    (rho_u, rho_w) from the disc centre sits at height (R - rho_u) sin(alpha) - delta0 above the
    tangent plane, where delta0 is how far the lowest rim point is pressed in. The surface
    itself lies at -(kappa_u u^2 + kappa_w w^2) / 2 (kappa > 0 convex, < 0 concave).
    The TCP is the lowest rim point (rho_u = R) for alpha > 0 and the disc centre for
    alpha = 0, so u = (rho_u - R) cos(alpha) resp. u = rho_u.

Pressure (elastic foundation, Winkler; Johnson, Contact Mechanics, 1985, sec. 5.8):
    p(u, w) = k_w * max(0, delta0 - (R - rho_u) sin(alpha) - (kappa_u u^2 + kappa_w w^2) / 2)
    with k_w = E_pad / t_pad [N/mm^3]; delta0 is solved so that the integral of p over the
    contact equals the normal force F. Pad deflection is taken along the surface normal
    (small-angle approximation) and the pad is assumed not to bottom out.

Sliding speed (spindle rotation plus feed): v = omega x r_disc + v_feed e_u, with
    omega = 2 pi Rs / 60, r_disc the in-plane radius vector from the disc axis, projected into
    the tangent plane; |v| is what Preston's law takes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from models.errors import check_range


@dataclass(frozen=True)
class DiscGeometry:
    """Sanding disc and pad.

    Attributes:
        radius_mm: Disc radius R [mm] (a 50 mm disc by default).
        tilt_deg: Angle between disc plane and surface [deg] (34, paper section 4.2).
        pad_stiffness_n_mm3: Winkler modulus of the foam pad, E_pad / t_pad [N/mm^3].
        spin_sign: +1 or -1, the sense of rotation about the tool axis.
    """

    radius_mm: float = 25.0
    tilt_deg: float = 34.0
    pad_stiffness_n_mm3: float = 0.2
    spin_sign: float = 1.0

    def __post_init__(self) -> None:
        check_range("disc.radius_mm", self.radius_mm, 5.0, 150.0, "mm")
        check_range("disc.tilt_deg", self.tilt_deg, 0.0, 60.0, "deg")
        check_range("disc.pad_stiffness_n_mm3", self.pad_stiffness_n_mm3, 0.005, 50.0, "N/mm^3")
        if self.spin_sign not in (1.0, -1.0):
            raise ValueError(f"disc.spin_sign = {self.spin_sign!r}; allowed: 1.0, -1.0")

    @property
    def tilt_rad(self) -> float:
        """Tilt angle [rad]."""
        return float(np.deg2rad(self.tilt_deg))


@dataclass(frozen=True)
class Footprint:
    """Pressure over the contact on a regular (u, w) grid, TCP at u = w = 0.

    Attributes:
        u_mm: Grid along the feed direction [mm], shape (Nu,).
        w_mm: Grid across the feed direction [mm], shape (Nw,).
        pressure_mpa: Contact pressure [MPa], shape (Nu, Nw); zero outside the contact.
        cell_area_mm2: Area of one grid cell on the surface [mm^2].
        force_n: Normal force the pressure integrates to [N].
        indentation_mm: Pressing depth delta0 of the lowest pad point [mm].
        disc: Disc the footprint belongs to.
    """

    u_mm: np.ndarray
    w_mm: np.ndarray
    pressure_mpa: np.ndarray
    cell_area_mm2: float
    force_n: float
    indentation_mm: float
    disc: DiscGeometry

    @property
    def width_mm(self) -> float:
        """Extent of the contact across the feed direction [mm]."""
        cols = np.flatnonzero(self.pressure_mpa.max(axis=0) > 0)
        dw = self.w_mm[1] - self.w_mm[0]
        return float(self.w_mm[cols[-1]] - self.w_mm[cols[0]] + dw) if cols.size else 0.0

    @property
    def contact_area_mm2(self) -> float:
        """Area where the pad presses [mm^2]."""
        return float(np.count_nonzero(self.pressure_mpa) * self.cell_area_mm2)

    def sliding_speed(self, spindle_rpm: float, feed_mm_s: float) -> np.ndarray:
        """Relative sliding speed |omega x r + v_feed| over the grid [mm/s], shape (Nu, Nw).

        Args:
            spindle_rpm: Spindle speed [rpm].
            feed_mm_s: Feed speed of the tool along +u [mm/s].

        Returns:
            Sliding speed at each grid point [mm/s].
        """
        return sliding_speed(self.disc, self.u_mm, self.w_mm, spindle_rpm, feed_mm_s)


def disc_radius_vector(disc: DiscGeometry, u_mm: np.ndarray, w_mm: np.ndarray) -> tuple:
    """In-plane radius vector (rho_u, rho_w) from the disc centre of surface points (u, w) [mm]."""
    a = disc.tilt_rad
    if disc.tilt_deg > 0:
        rho_u = disc.radius_mm + np.asarray(u_mm) / np.cos(a)
    else:
        rho_u = np.asarray(u_mm, dtype=float)
    return rho_u, np.asarray(w_mm, dtype=float)


def sliding_speed(
    disc: DiscGeometry, u_mm: np.ndarray, w_mm: np.ndarray, spindle_rpm: float, feed_mm_s: float
) -> np.ndarray:
    """Sliding speed at surface points (u[:, None], w[None, :]) [mm/s].

    Args:
        disc: Disc geometry.
        u_mm: Coordinates along the feed [mm], shape (Nu,).
        w_mm: Coordinates across the feed [mm], shape (Nw,).
        spindle_rpm: Spindle speed [rpm].
        feed_mm_s: Feed speed along +u [mm/s].

    Returns:
        |v| [mm/s], shape (Nu, Nw).
    """
    rho_u, rho_w = disc_radius_vector(disc, u_mm, w_mm)
    omega = disc.spin_sign * 2.0 * np.pi * spindle_rpm / 60.0
    # omega x r in the disc plane is omega * (-rho_w, rho_u); its u part projects by cos(alpha).
    vu = -omega * rho_w[None, :] * np.cos(disc.tilt_rad) + feed_mm_s
    vw = omega * rho_u[:, None] * np.ones_like(rho_w)[None, :]
    return np.sqrt(vu * vu + vw * vw)


def _penetration(disc, u, w, kappa_u, kappa_w):
    """Penetration of the unloaded pad into the surface at delta0 = 0 [mm] (negative: gap)."""
    rho_u, rho_w = disc_radius_vector(disc, u, w)
    inside = rho_u[:, None] ** 2 + rho_w[None, :] ** 2 <= disc.radius_mm**2
    base = -(disc.radius_mm - rho_u[:, None]) * np.sin(disc.tilt_rad)
    base = base - 0.5 * (kappa_u * u[:, None] ** 2 + kappa_w * w[None, :] ** 2)
    return np.where(inside, base, -np.inf)


def _solve_indentation(pen, cell_area, k_w, force):
    """Bisection for delta0 with k_w * sum(max(0, pen + delta0)) * cell_area = force."""
    lo, hi = 0.0, 1.0
    while k_w * np.maximum(pen + hi, 0.0).sum() * cell_area < force:
        hi *= 2.0
        if hi > 1e3:
            raise ValueError("force cannot be carried by the pad: no contact found")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if k_w * np.maximum(pen + mid, 0.0).sum() * cell_area < force:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _projected_extent(disc: DiscGeometry) -> tuple[float, float]:
    """u range of the whole disc projected into the tangent plane [mm]."""
    r = disc.radius_mm
    m = 0.03 * r  # a margin of zero pressure around the disc
    if disc.tilt_deg > 0:
        return -2.0 * r * np.cos(disc.tilt_rad) - m, m
    return -r - m, r + m


@lru_cache(maxsize=4096)
def _footprint_cached(force_n, disc, kappa_u, kappa_w, nu, nw):
    r = disc.radius_mm
    u0, u1 = _projected_extent(disc)
    # Coarse pass over the whole disc to find the contact's bounding box.
    uc = np.linspace(u0, u1, 97)
    wc = np.linspace(-1.03 * r, 1.03 * r, 97)
    pen_c = _penetration(disc, uc, wc, kappa_u, kappa_w)
    area_c = (uc[1] - uc[0]) * (wc[1] - wc[0])
    d0 = _solve_indentation(pen_c, area_c, disc.pad_stiffness_n_mm3, force_n)
    rows = np.flatnonzero((pen_c + 1.1 * d0 > 0).any(axis=1))
    cols = np.flatnonzero((pen_c + 1.1 * d0 > 0).any(axis=0))
    ua = uc[max(rows[0] - 1, 0)]
    ub = uc[min(rows[-1] + 1, uc.size - 1)]
    wa = wc[max(cols[0] - 1, 0)]
    wb = wc[min(cols[-1] + 1, wc.size - 1)]
    # Fine pass over the box; cell centres so that sums are midpoint-rule integrals.
    du, dw = (ub - ua) / nu, (wb - wa) / nw
    u = ua + du * (np.arange(nu) + 0.5)
    w = wa + dw * (np.arange(nw) + 0.5)
    pen = _penetration(disc, u, w, kappa_u, kappa_w)
    d0 = _solve_indentation(pen, du * dw, disc.pad_stiffness_n_mm3, force_n)
    p = disc.pad_stiffness_n_mm3 * np.maximum(pen + d0, 0.0)
    p.setflags(write=False)
    u.setflags(write=False)
    w.setflags(write=False)
    return Footprint(u, w, p, float(du * dw), float(force_n), float(d0), disc)


def contact_footprint(
    force_n: float,
    disc: DiscGeometry | None = None,
    curvature_feed_1_mm: float = 0.0,
    curvature_cross_1_mm: float = 0.0,
    resolution: tuple[int, int] = (48, 96),
) -> Footprint:
    """Pressure distribution of the disc pressed with ``force_n`` on a locally quadric surface.

    Args:
        force_n: Normal contact force [N], > 0.
        disc: Disc and pad; the default 50 mm disc at 34 degrees when None.
        curvature_feed_1_mm: Surface curvature along the feed direction [1/mm] (> 0 convex).
        curvature_cross_1_mm: Surface curvature across the feed direction [1/mm].
        resolution: Grid points (Nu, Nw) over the contact's bounding box.

    Returns:
        The footprint; results are cached, so treat arrays as read-only.
    """
    check_range("force_n", force_n, 1e-3, 1e4, "N")
    disc = disc or DiscGeometry()
    for name, k in (("curvature_feed_1_mm", curvature_feed_1_mm), ("curvature_cross_1_mm", curvature_cross_1_mm)):
        check_range(name, k, -1.0 / disc.radius_mm, 1.0 / disc.radius_mm, "1/mm")
    return _footprint_cached(float(force_n), disc, float(curvature_feed_1_mm), float(curvature_cross_1_mm), *resolution)
