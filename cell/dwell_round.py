"""One round of passes over a region: the joint position-resolved feed schedule of its active zones.

Every zone still being ground makes one pass per round, at the (F, Rs, Ms) its decision maker
chose, which gives the zone-mean depth d_z the cell expects at the uniform feed Ms. What the
round is to remove is a map over the whole region, built from the latest gauge map (readings
interpolated over the region, models.gauge_map): with the excess e(x) = thickness - target - aim,
every point of an active zone is to lose the same share s of its excess, s the smallest share
d_z / e_z the zones' decision makers asked for (e_z: the zone's mean excess), and a finished
zone is to lose nothing (``round_map``). Every point approaches the aim at one pace, the map
stays continuous across zone borders, and the zones of a region reach the band in step. One
bounded least-squares problem over all active zones' chords (models.dwell) then gives each
chord's feed: abutting zones are scheduled together, so what one zone's footprint takes from
its neighbour is planned in the neighbour's map, and finished neighbours are weighted
``FINISHED_WEIGHT`` times so that the active zone's border lines spare them what they can.
With ``feed_mode = "uniform"`` every chord runs at Ms (the paper's approach) and the same
columns only predict the removal map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from controllers.raster import KIND_GRIND, KIND_LEAD_IN, KIND_LEAD_OUT, ZonePath
from controllers.timing import TimedPath, line_slices
from models.dwell import DwellProblem, chord_columns, solve_dwell
from models.field import ThicknessField
from models.footprint import contact_footprint
from models.process import FEED_RANGE_MM_S, SPINDLE_RANGE_RPM
from models.removal import StrokeTable

FINISHED_WEIGHT = 4.0
"""Weight of a finished zone's points against an active zone's in the feed schedule [-]."""
RAMP_MM = 5.0
"""Force ramp at the outer end of each lead (controllers.timing's default) [mm]."""


@dataclass
class Chords:
    """The grinding chords of one zone pass and how their feeds map onto its waypoints.

    Attributes:
        segment: Path segment (waypoint i -> i + 1) of each free chord, (J,).
        chains: Chord indices line by line, in the order they are ground.
        columns: Removal per chord over the region's evaluation points at the uniform feed [mm], (N, J).
    """

    segment: np.ndarray
    chains: tuple[np.ndarray, ...]
    columns: sparse.csc_matrix


def zone_chords(
    path: ZonePath, field: ThicknessField, table: StrokeTable, k: float, rows: np.ndarray, n_rows: int
) -> Chords:
    """Cut a zone pass into chords and compute their removal columns.

    A free chord is one waypoint interval of a raster line; a line's lead-in and lead-out run at
    the feed of its first and last chord (controllers.timing), so their removal, with the force
    ramp on their outer ``RAMP_MM`` counted at half, is added to those chords' columns.

    Args:
        path: The zone pass as it will run (direction included).
        field: The part's thickness field.
        table: Stroke table at the pass's force, spindle speed and mean feed, k = 1.
        k: Estimated removal coefficient [mm/mm at 1 MPa].
        rows: Evaluation row of every field vertex, -1 elsewhere, (V,).
        n_rows: Number of evaluation rows.
    """
    kinds, pts, nrm = path.kinds, path.points_mm, path.normals
    pieces, owner, scale = [], [], []  # (start, end, normal), free chord, factor
    segment, chains, chain = [], [], []
    for i in range(len(kinds) - 1):
        kind = kinds[i + 1]
        if kind == KIND_LEAD_IN:
            chain, lead_in = [], (pts[i], pts[i + 1], nrm[i + 1])
        elif kind == KIND_GRIND:
            if not chain:
                _add_lead(pieces, owner, scale, *lead_in, len(segment), ramp_at_start=True)
            chain.append(len(segment))
            segment.append(i)
            pieces.append((pts[i], pts[i + 1], nrm[i + 1]))
            owner.append(chain[-1])
            scale.append(1.0)
        elif kind == KIND_LEAD_OUT:
            if not chain:  # a line of one point: its lead-in carries the chord
                chain.append(len(segment))
                segment.append(i - 1)
                _add_lead(pieces, owner, scale, *lead_in, chain[-1], ramp_at_start=True)
            _add_lead(pieces, owner, scale, pts[i], pts[i + 1], nrm[i + 1], chain[-1], ramp_at_start=False)
            chains.append(np.asarray(chain))
            chain = []
    p = np.asarray([x[0] for x in pieces]), np.asarray([x[1] for x in pieces]), np.asarray([x[2] for x in pieces])
    cols = chord_columns(field, table, *p, rows, n_rows, k * np.asarray(scale))
    merge = sparse.csc_matrix(
        (np.ones(len(owner)), (np.arange(len(owner)), np.asarray(owner))), (len(owner), len(segment))
    )
    return Chords(np.asarray(segment, dtype=np.intp), tuple(chains), (cols @ merge).tocsc())


def _add_lead(pieces, owner, scale, a, b, n, chord, ramp_at_start: bool) -> None:
    """A lead as two pieces: the force ramp (counted at half) and the part at full force."""
    length = float(np.linalg.norm(b - a))
    cut = min(RAMP_MM, length) / max(length, 1e-9)
    mid = a + (b - a) * (cut if ramp_at_start else 1.0 - cut)
    parts = ((a, mid, 0.5), (mid, b, 1.0)) if ramp_at_start else ((a, mid, 1.0), (mid, b, 0.5))
    for s, e, f in parts:
        if np.linalg.norm(e - s) > 1e-6:
            pieces.append((s, e, n))
            owner.append(chord)
            scale.append(f)


def pass_table(force_n: float, spindle_rpm: float, feed_mm_s: float, exponent: float, disc) -> StrokeTable:
    """Stroke table of a pass's footprint at k = 1 and its mean feed (flat surface, as models.zone_pass)."""
    return StrokeTable.build(contact_footprint(force_n, disc), 1.0, exponent, spindle_rpm, feed_mm_s)


def round_map(chords, process, excess_mm, zone_of, active, depth_mm, zone_mean_excess, quantile: float = 0.05):
    """The round's wanted removal over the region: one share of every point's excess.

    Each active zone's decision maker asks for the share ``f_z = d_z / e_z`` of its zone's mean
    excess. The round takes the smallest of them, and no more than any zone's pass can give its
    points with room to shape (where a decision maker chose its strongest pass no chord can get
    more, so the share is capped at the ``quantile`` of ``g_max u(x) / e(x)`` over the zone's
    points, u the uniform pass's removal and g_max from ``dwell_bounds``). One share for the
    whole region keeps the wanted map continuous across zone borders and brings the zones to
    the band in step, so that no zone is finished while its neighbour still has a deep pass to
    make beside it.

    Args:
        chords: The active zones' chords, aligned with ``active``.
        process: Their (F, Rs, Ms), (A, 3).
        excess_mm: Estimated excess e(x) over the region [mm], (N,).
        zone_of: Position of each point's zone in the region's zone list, (N,).
        active: Positions of the active zones, (A,).
        depth_mm: The decision makers' zone-mean depths d_z, by position [mm].
        zone_mean_excess: Mean excess at each zone's gauge points, by position [mm].
        quantile: Share of a zone's points allowed to stay short of the share [-].

    Returns:
        (target [mm], weight factor [-]) over the region's points, and the share [-].
    """
    e = np.maximum(np.asarray(excess_mm, dtype=float), 0.0)
    uniform = sum(c.columns @ np.ones(c.columns.shape[1]) for c in chords)
    share = 1.0
    for z, (_, rs, ms) in zip(active, np.asarray(process, dtype=float)):
        e_z = float(zone_mean_excess[z])
        share = min(share, float(depth_mm[z]) / e_z if e_z > 1e-9 else 1.0)
        on = (zone_of == z) & (e > 1e-6)
        if np.any(on):
            share = min(share, float(np.quantile(dwell_bounds(ms, rs)[1] * uniform[on] / e[on], quantile)))
    on = np.isin(zone_of, active)
    return np.where(on, max(share, 0.0) * e, 0.0), np.where(on, 1.0, FINISHED_WEIGHT), share


def dwell_bounds(feed_mm_s: float, spindle_rpm: float) -> tuple[float, float]:
    """Smallest and largest relative intensity g a chord can get around (Rs, Ms) [-].

    Removal along a chord scales as 1 / feed and as the spindle speed (the sliding speed is
    the disc's, the feed's share of it is under 0.2 %), so with the feed within its range and
    the spindle within its own, ``g = (Ms / v) (rpm / Rs)`` spans these bounds.
    """
    lo = (feed_mm_s / FEED_RANGE_MM_S[1]) * (SPINDLE_RANGE_RPM[0] / spindle_rpm)
    hi = (feed_mm_s / FEED_RANGE_MM_S[0]) * (SPINDLE_RANGE_RPM[1] / spindle_rpm)
    return lo, hi


def schedule(
    chords: list[Chords], process: np.ndarray, target_mm, weight, resolved: bool, over_weight: float = 1.0
) -> list[np.ndarray]:
    """Relative intensity per chord of every active zone's pass, solved together.

    Args:
        chords: The active zones' chords (columns over the same evaluation points).
        process: Their (F, Rs, Ms), (A, 3).
        target_mm: Wanted removal per evaluation point [mm].
        weight: Weight per evaluation point [-].
        resolved: Solve the schedule; False keeps every chord at (Rs, Ms) (g = 1).
        over_weight: Weight factor of over-removed points in the fit (models.dwell.solve_dwell).

    Returns:
        g per chord, one array per zone.
    """
    sizes = [c.columns.shape[1] for c in chords]
    if not resolved or not chords:
        return [np.ones(n) for n in sizes]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    bounds = [dwell_bounds(p[2], p[1]) for p in np.asarray(process, dtype=float)]
    lo = np.concatenate([np.full(n, b[0]) for n, b in zip(sizes, bounds)])
    hi = np.concatenate([np.full(n, b[1]) for n, b in zip(sizes, bounds)])
    chains = tuple(ch + off for c, off in zip(chords, offsets) for ch in c.chains)
    a = sparse.hstack([c.columns for c in chords]).tocsc()
    g = solve_dwell(DwellProblem(a, np.zeros(a.shape[0]), target_mm, weight, lo, hi, chains), over_weight=over_weight)
    return [g[offsets[i] : offsets[i + 1]] for i in range(len(chords))]


def chord_commands(path: ZonePath, chords: Chords, g: np.ndarray, process) -> tuple[np.ndarray, np.ndarray]:
    """Feed per waypoint and spindle share per chord that give each chord its intensity g.

    The feed carries the shaping first (v = Ms / g within the feed range); what the feed range
    cannot give, the spindle speed does (rpm = Rs g v / Ms within the spindle range).

    Returns:
        (feed of the motion ending at each waypoint [mm/s], (P,); spindle share per chord [-], (J,)).
    """
    _, rs, ms = (float(x) for x in process)
    v = np.clip(ms / np.maximum(g, 1e-9), *FEED_RANGE_MM_S)
    share = np.clip(g * v / ms, SPINDLE_RANGE_RPM[0] / rs, SPINDLE_RANGE_RPM[1] / rs)
    feed = np.full(len(path.kinds), ms)
    feed[chords.segment + 1] = v
    return feed, share


def sample_chords(path: ZonePath, chords: Chords, tp: TimedPath) -> np.ndarray:
    """The chord each sample of a timed pass lies on, -1 off the chords, (N,)."""
    seg_len = np.linalg.norm(np.diff(path.points_mm, axis=0), axis=1)
    where = np.full(len(path.kinds), -1)
    where[chords.segment] = np.arange(len(chords.segment))
    out = np.full(len(tp.t_s), -1)
    for line, (a, b) in line_slices(tp).items():
        pts = np.flatnonzero(path.line == line)  # the lead's start, the line's points, the lead's end
        knots = np.concatenate([[0.0], np.cumsum(seg_len[pts[:-1]])])
        seg = pts[:-1][np.clip(np.searchsorted(knots, tp.s_mm[a:b], side="right") - 1, 0, len(pts) - 2)]
        out[a:b] = where[seg]
    return out


def share_chord(on_chord: np.ndarray, tp: TimedPath) -> np.ndarray:
    """The chord whose spindle share each sample runs at, -1 off the line sections, (N,).

    A sample on a chord runs at that chord's share. A line's lead-in and lead-out run at the
    share of the line's first and last chord: their removal is counted in those chords'
    columns (``zone_chords``), so they must get those chords' intensity. Run at the full speed
    instead, the region's edge rows got up to 1.35 times the planned removal in a round (most
    on the finishing passes, whose shares lie well below 1): the spindle then changes speed at
    the line's first and last chords, whose footprints cover those rows.
    """
    out = np.asarray(on_chord).copy()
    for a, b in line_slices(tp).values():
        section = out[a:b]  # a view: filled in place
        on = np.flatnonzero(section >= 0)
        if on.size:
            i = np.arange(b - a)
            pos = np.searchsorted(on, i)
            after, before = on[np.minimum(pos, on.size - 1)], on[np.maximum(pos - 1, 0)]
            nearest = np.where(np.abs(before - i) < np.abs(after - i), before, after)
            off = section < 0
            section[off] = section[nearest[off]]
    return out


def realised_dwell(chords: Chords, on_chord: np.ndarray, tp: TimedPath, process, intensity, path) -> np.ndarray:
    """Relative intensity each chord actually got: its time x Ms / its length, at each sample's intensity [-].

    Args:
        chords: The pass's chords.
        on_chord: Chord of every sample, -1 off the chords (``sample_chords``), (N,).
        tp: The timed pass.
        process: (F, Rs, Ms) of the pass.
        intensity: Removal rate of every sample against the plan's at the uniform feed, (N,) or a
            scalar: the chord's spindle share, times what the spindle trim could hold of the
            round's paper capability (cell.episode).
        path: The pass's path.
    """
    _, _, ms = (float(x) for x in process)
    dt = float(tp.t_s[1] - tp.t_s[0]) if len(tp.t_s) > 1 else float(tp.t_s[0])
    on = on_chord >= 0
    weight = np.broadcast_to(np.asarray(intensity, dtype=float), on_chord.shape)[on] * dt
    time = np.bincount(on_chord[on], weights=weight, minlength=len(chords.segment))
    length = np.linalg.norm(np.diff(path.points_mm, axis=0), axis=1)[chords.segment]
    return np.where(length > 1e-9, time * ms / np.maximum(length, 1e-9), 1.0)


__all__ = [
    "FINISHED_WEIGHT",
    "Chords",
    "chord_commands",
    "dwell_bounds",
    "pass_table",
    "realised_dwell",
    "round_map",
    "sample_chords",
    "schedule",
    "share_chord",
    "zone_chords",
]
