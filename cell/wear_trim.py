"""Paper-wear trim of the spindle speed along a pass: an even removal rate while the paper dulls.

A pass at F = 65 N and Ms = 2 mm/s runs for several minutes, and the paper's capability
(models.sandpaper: break-in, grain wear, loading) falls along it by 10-15 %: the first lines
cut deeper than the last, which leaves a gradient across the zone that one parameter set per
zone cannot take out again. The cell therefore trims the spindle speed along the pass by the
capability the catalogue's paper model predicts for it, omega(t) = Rs * c_ref / c(t): the
removal rate (linear in the sliding speed, hence in omega) stays at its value at capability
c_ref all along the pass. c_ref is the pass mean of c(t), so the pass removes on average what
the untrimmed pass would, unless that would need more than the spindle's top speed, in which
case c_ref is lowered until the last line runs at the top speed.

The prediction uses what the cell knows, never the task's hidden factors: the catalogue's wear
and loading laws from the paper's state at the pass start, the abrasion work of the planned
force and speed, and the removed volume from the decision bridge's running removal-rate
estimate (Ma against the catalogue nominal). Two fixed-point rounds settle the coupling of
the trimmed speed and the abrasion work it does.
"""

from __future__ import annotations

import math

import numpy as np

from controllers.timing import TimedPath
from models.catalogue import Coating, Sandpaper
from models.process import SPINDLE_RANGE_RPM
from models.sandpaper import SandpaperState, capability_along
from models.zone_pass import MS_REF_MM_S, RS_REF_RPM, ZonePassModel

CONTACT_SHARE = 0.1
"""Share of the force command above which a sample counts as in contact [-]."""


def spindle_trim(*args, **kwargs) -> np.ndarray:
    """Spindle-speed share per sample of a timed pass that evens its removal rate.

    Arguments as ``trim_and_capability``; returns its multiplier of Rs per sample, (N,): 1 off
    contact; Rs times it never exceeds top_rpm.
    """
    return trim_and_capability(*args, **kwargs)[0]


def trim_and_capability(
    tp: TimedPath,
    process: tuple[float, float, float],
    paper: SandpaperState,
    sandpaper: Sandpaper,
    coating: Coating,
    k_estimate: float,
    exponent: float,
    zone_model: ZonePassModel,
    disc_radius_mm: float,
    friction: float = 0.5,
    top_rpm: float = SPINDLE_RANGE_RPM[1],
    rounds: int = 2,
    reference: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``spindle_trim``'s multiplier and the capability the paper model predicts per sample along it.

    The product of the two is the removal rate the pass runs at relative to a fresh paper's at
    Rs: constant at the reference where the spindle has headroom, lower once the top speed
    lowers the reference. The cell reads the pass's planned removal with it.

    Args:
        tp: The timed pass (its force_scale marks contact).
        process: (F [N], Rs [rpm], Ms [mm/s]) of the pass.
        paper: The paper's state at the pass start.
        sandpaper: Catalogue entry of the fitted paper.
        coating: Catalogue entry of the coating.
        k_estimate: Estimated removal coefficient of a fresh paper on this zone [mm/mm at 1 MPa].
        exponent: Pressure exponent [-].
        zone_model: The zone pass model (volume per mm of travel).
        disc_radius_mm: Disc radius (for the abrasion work) [mm].
        friction: Friction coefficient of the abrasion work [-].
        top_rpm: Highest spindle speed the trim may ask for [rpm].
        rounds: Fixed-point rounds.
        reference: Capability c_ref to hold the removal rate at [-]; None takes the pass mean
            (cell.episode holds every pass of a round at the capability the round started
            with, so that a paper changed within the round does not cut deeper than planned).

    Returns:
        (multiplier of Rs per sample, (N,): 1 off contact, Rs times it never above top_rpm;
        predicted capability per sample, (N,)).
    """
    f, rs, _ = (float(x) for x in process)
    dt = np.diff(tp.t_s, prepend=tp.t_s[0] - (tp.t_s[1] - tp.t_s[0]))
    share = np.asarray(tp.force_scale, dtype=float)
    contact = share > CONTACT_SHARE
    dt_c = np.where(contact, dt, 0.0)
    force = f * share
    vol_rate = zone_model.volume_per_mm(np.maximum(force, 1e-3), exponent) * MS_REF_MM_S / RS_REF_RPM
    scale = np.ones_like(dt)
    for _ in range(rounds):
        rpm = rs * scale
        omega = rpm * 2.0 * math.pi / 60.0
        work = friction * force * omega * disc_radius_mm * dt_c * 1e-6
        cap = capability_along(sandpaper, coating, paper, dt_c, work, 0.0 * dt_c)
        volume = k_estimate * cap * vol_rate * rpm * dt_c
        cap = capability_along(sandpaper, coating, paper, dt_c, work, volume)
        c = cap[contact]
        if c.size == 0:
            return scale, cap
        ref = float(c.mean()) if reference is None else float(reference)
        ref = min(ref, float(c.min()) * top_rpm / rs)
        scale = np.where(contact, ref / cap, 1.0)
    return np.minimum(scale, top_rpm / rs), cap
