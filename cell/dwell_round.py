"""One round of passes over a region: the joint position-resolved feed schedule of its active zones.

Every zone still being ground makes one pass per round, at the (F, Rs, Ms) its decision maker
chose, which gives the zone-mean depth d_z the cell expects at the uniform feed Ms. What the
round is to remove is a map over the whole region, built from the latest gauge map (readings
interpolated over the region, models.gauge_map): with the excess e(x) = thickness - target - aim
and its zone mean e_z at the zone's gauge points, zone z is to lose
    b(x) = max(0, d_z + min(d_z / e_z, 1) (e(x) - e_z)),
i.e. the same share d_z / e_z of every point's excess (each point approaches the aim at the
pace the decision maker chose for the mean, so a zone's points arrive together), and a zone
that is already finished is to lose nothing. One bounded least-squares problem over all
active zones' chords (models.dwell) then gives each chord's feed: abutting zones are
scheduled together, so what one zone's footprint takes from its neighbour is planned in the
neighbour's map, and finished neighbours are weighted ``FINISHED_WEIGHT`` times so the active
zone's border lines spare them what they can. With ``feed_mode = "uniform"`` every chord runs at
Ms (the paper's approach) and the same columns only predict the removal map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from controllers.raster import KIND_GRIND, KIND_LEAD_IN, KIND_LEAD_OUT, ZonePath
from controllers.timing import TimedPath, chord_dwell
from models.dwell import DwellProblem, chord_columns, solve_dwell
from models.field import ThicknessField
from models.footprint import contact_footprint
from models.process import FEED_RANGE_MM_S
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
    merge = sparse.csc_matrix((np.ones(len(owner)), (np.arange(len(owner)), np.asarray(owner))), (len(owner), len(segment)))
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


def round_targets(excess_mm, zone_of, zone_mean_excess, depth_mm, active) -> tuple[np.ndarray, np.ndarray]:
    """Wanted removal and weight class per evaluation point (see the module docstring).

    Args:
        excess_mm: Estimated excess e(x) over the region [mm], (N,).
        zone_of: Position of each point's zone in the round's zone list, (N,).
        zone_mean_excess: Mean excess at each zone's gauge points [mm], (Z,).
        depth_mm: The decision makers' zone-mean depths d_z [mm], (Z,) (ignored where inactive).
        active: Whether each zone is ground in this round, (Z,).

    Returns:
        (target [mm], weight factor [-]) per point.
    """
    e_z = np.asarray(zone_mean_excess, dtype=float)[zone_of]
    d = np.asarray(depth_mm, dtype=float)[zone_of]
    share = np.where(e_z > 1e-9, np.minimum(d / np.maximum(e_z, 1e-9), 1.0), 1.0)
    on = np.asarray(active, bool)[zone_of]
    target = np.where(on, np.maximum(d + share * (np.asarray(excess_mm) - e_z), 0.0), 0.0)
    return target, np.where(on, 1.0, FINISHED_WEIGHT)


def schedule(chords: list[Chords], feeds_mm_s, target_mm, weight, resolved: bool) -> list[np.ndarray]:
    """Relative dwell per chord of every active zone's pass, solved together.

    Args:
        chords: The active zones' chords (columns over the same evaluation points).
        feeds_mm_s: Each zone's mean feed Ms [mm/s].
        target_mm: Wanted removal per evaluation point [mm].
        weight: Weight per evaluation point [-].
        resolved: Solve the schedule; False keeps every chord at Ms (g = 1).

    Returns:
        g per chord, one array per zone.
    """
    sizes = [c.columns.shape[1] for c in chords]
    if not resolved or not chords:
        return [np.ones(n) for n in sizes]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    lo = np.concatenate([np.full(n, ms / FEED_RANGE_MM_S[1]) for n, ms in zip(sizes, feeds_mm_s)])
    hi = np.concatenate([np.full(n, ms / FEED_RANGE_MM_S[0]) for n, ms in zip(sizes, feeds_mm_s)])
    chains = tuple(ch + off for c, off in zip(chords, offsets) for ch in c.chains)
    a = sparse.hstack([c.columns for c in chords]).tocsc()
    g = solve_dwell(DwellProblem(a, np.zeros(a.shape[0]), target_mm, weight, lo, hi, chains))
    return [g[offsets[i] : offsets[i + 1]] for i in range(len(chords))]


def point_feeds(path: ZonePath, chords: Chords, g: np.ndarray, feed_mm_s: float) -> np.ndarray:
    """Feed of the motion ending at each waypoint [mm/s], (P,): Ms / g on the chords, Ms elsewhere."""
    feed = np.full(len(path.kinds), float(feed_mm_s))
    feed[chords.segment + 1] = np.clip(feed_mm_s / g, *FEED_RANGE_MM_S)
    return feed


def realised_dwell(path: ZonePath, chords: Chords, tp: TimedPath, feed_mm_s: float) -> np.ndarray:
    """Relative dwell each chord actually got in the timed pass (time spent x Ms / length) [-]."""
    on = np.isin(path.kinds, (KIND_LEAD_IN, KIND_GRIND, KIND_LEAD_OUT))
    seg_len = np.linalg.norm(np.diff(path.points_mm, axis=0), axis=1)
    g = np.ones(len(chords.segment))
    where = {int(s): j for j, s in enumerate(chords.segment)}
    i, n = 0, len(path.kinds)
    while i < n - 1:
        if not on[i + 1]:
            i += 1
            continue
        j = i + 1
        while j + 1 < n and on[j + 1]:
            j += 1
        knots = np.concatenate([[0.0], np.cumsum(seg_len[i:j])])
        dwell = chord_dwell(tp, knots, int(path.line[j - 1]))
        for k, seg in enumerate(range(i, j)):
            if seg in where and seg_len[seg] > 1e-9:
                g[where[seg]] = dwell[k] * feed_mm_s / seg_len[seg]
        i = j
    return g


__all__ = [
    "FINISHED_WEIGHT",
    "Chords",
    "pass_table",
    "point_feeds",
    "realised_dwell",
    "round_targets",
    "schedule",
    "zone_chords",
]
