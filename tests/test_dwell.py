"""Position-resolved feed: the dwell-time solver and the modulated-line timing."""

import numpy as np
import pytest

from controllers.raster import RasterConfig, plan_zone
from controllers.timing import TimingConfig, line_slices, time_path
from models.dwell import DwellProblem, chord_columns, solve_dwell
from models.errors import ConfigError
from models.field import ThicknessField
from models.footprint import contact_footprint
from models.removal import StrokeTable
from models.surface import plate_mesh

SPACING = 12.2
REGION = (20.0, 220.0, 20.0, 170.0)  # x0, x1, y0, y1 [mm]


def _plate_problem(ms: float = 6.0):
    """Lines along y over a 200 x 150 mm region of a plate, 5 mm chords, one line beyond each x-edge."""
    mesh = plate_mesh(240.0, 190.0, 2.0)
    field = ThicknessField.from_mesh(mesh, 3.0)
    table = StrokeTable.build(contact_footprint(40.0), 1.0, 0.85, 350.0, ms)
    x0, x1, y0, y1 = REGION
    starts, ends, chains = [], [], []
    for i, x in enumerate(np.arange(x0 - SPACING / 2, x1 + SPACING, SPACING)):
        y = np.arange(y0 - 15.0, y1 + 15.01, 5.0)
        y = y[::-1] if i % 2 else y
        chains.append(np.arange(len(starts), len(starts) + len(y) - 1))
        starts += [[x, a, 0.0] for a in y[:-1]]
        ends += [[x, b, 0.0] for b in y[1:]]
    v = mesh.vertices
    inside = (v[:, 0] >= x0) & (v[:, 0] <= x1) & (v[:, 1] >= y0) & (v[:, 1] <= y1)
    rows = np.full(len(v), -1)
    rows[inside] = np.arange(inside.sum())
    normals = np.tile([0.0, 0.0, 1.0], (len(starts), 1))
    a = chord_columns(field, table, np.array(starts), np.array(ends), normals, rows, int(inside.sum()), 1e-4)
    return a, v[inside], tuple(chains)


def test_the_feed_solver_reproduces_a_known_removal_map():
    """A map made by a known feed schedule is reproduced to 1 % of its mean depth (rms), 3 % at worst."""
    a, _, chains = _plate_problem()
    ms = 6.0
    lo, hi = np.full(a.shape[1], ms / 10.0), np.full(a.shape[1], ms / 2.0)
    # a smooth schedule within the feed range: relative dwell 0.7-1.3 varying along and across the lines
    g_true = np.ones(a.shape[1])
    for c in chains:
        t = np.linspace(0.0, 1.0, len(c))
        g_true[c] = 1.0 + 0.3 * np.sin(2 * np.pi * (t + c[0] / a.shape[1]))
    b = a @ g_true
    assert np.ptp(b) / b.mean() > 0.4  # the map is far from uniform
    g = solve_dwell(DwellProblem(a, np.zeros(len(b)), b, np.ones(len(b)), lo, hi, chains))
    err = (a @ g - b) / b.mean()
    assert np.sqrt(np.mean(err**2)) < 0.01
    assert np.abs(err).max() < 0.03
    assert np.all((g >= lo) & (g <= hi))


def test_the_feed_solver_keeps_to_the_feed_range():
    """A map that would need a feed above 10 mm/s gets the bound, not a value beyond it."""
    a, _, chains = _plate_problem()
    ms = 9.0
    lo, hi = np.full(a.shape[1], ms / 10.0), np.full(a.shape[1], ms / 2.0)
    b = 0.3 * (a @ np.ones(a.shape[1]))  # less than even the fastest feed, 10 mm/s, removes (0.9 of Ms)
    g = solve_dwell(DwellProblem(a, np.zeros(len(b)), b, np.ones(len(b)), lo, hi, chains))
    assert np.all(g >= lo) and np.median(g) == pytest.approx(lo[0])


def test_dwell_bounds_are_checked():
    a, _, chains = _plate_problem()
    lo, hi = np.ones(a.shape[1]), np.full(a.shape[1], 0.5)
    with pytest.raises(ConfigError, match="dwell bounds"):
        solve_dwell(DwellProblem(a, np.zeros(a.shape[0]), np.zeros(a.shape[0]), np.ones(a.shape[0]), lo, hi, chains))


def test_ruckig_limits_hold_on_a_modulated_line():
    """Feeds changing chord by chord: speed within each chord's feed, |a| and |jerk| within the limits."""
    mesh = plate_mesh(120.0, 100.0, 2.0)
    path = plan_zone(mesh, 0, np.arange(len(mesh.vertices)), RasterConfig())
    q = np.cumsum(np.full((len(path.kinds), 6), 1e-3), axis=0)
    feeds = np.random.default_rng(0).uniform(2.0, 10.0, len(path.kinds))
    cfg = TimingConfig()
    tp = time_path(path, q, 6.0, np.full(6, 3.0), cfg=cfg, point_feed_mm_s=feeds)
    dt = cfg.control_dt_s
    for a, b in line_slices(tp).values():
        s = tp.s_mm[a:b]
        v = np.diff(np.concatenate([[0.0], s])) / dt
        acc = np.diff(v) / dt
        jerk = np.diff(acc) / dt
        assert v.max() <= 10.0 + 1e-6 and v.min() >= -1e-9
        assert np.abs(acc).max() <= cfg.path_accel_mm_s2 * (1 + 1e-6)
        assert np.abs(jerk).max() <= cfg.path_jerk_mm_s3 * (1 + 1e-3)
    # on every chord the speed stays at or below the chord's feed (a lead at its line's end chord's)
    seg = np.linalg.norm(np.diff(path.points_mm, axis=0), axis=1)
    for line, (a, b) in line_slices(tp).items():
        s = tp.s_mm[a:b]
        pts = np.flatnonzero(path.line == line)  # lead start, the line's points, lead end
        knots = np.concatenate([[0.0], np.cumsum(seg[pts[:-1]])])
        allowed = feeds[pts[1:]].copy()
        allowed[0], allowed[-1] = allowed[1], allowed[-2]
        chord = np.clip(np.searchsorted(knots, s[1:], side="right") - 1, 0, len(knots) - 2)
        v = np.diff(s) / dt
        assert np.all(v <= allowed[chord] + cfg.path_accel_mm_s2 * dt)


def test_segments_entered_faster_than_their_feed_sample_as_ruckig_itself_samples_them():
    """A short segment entered above its feed starts with ruckig's brake phases; the array
    sampling of the motion profile must hold them as ruckig's own per-sample evaluation does."""
    from controllers.timing import _sample, _sample_1d, _trajectory

    rng = np.random.default_rng(3)
    braking = 0
    for _ in range(50):
        n = int(rng.integers(2, 8))
        knots = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 5.0, n))])
        feeds = rng.uniform(2.0, 10.0, n)
        entry = np.concatenate([[0.0], np.minimum(1.5 * feeds[1:], 10.0)])  # above each segment's feed
        exit_ = np.concatenate([np.minimum(feeds[:-1], feeds[1:]), [0.0]])
        trs = [
            _trajectory([knots[k]], [knots[k + 1]], [feeds[k]], [1000.0], [20000.0], [entry[k]], [exit_[k]])
            for k in range(n)
        ]
        braking += sum(tr.profiles[0][0].brake.duration > 0.0 for tr in trs)
        (p_ref, v_ref), (p, v) = _sample(trs, 0.002), _sample_1d(trs, 0.002)
        np.testing.assert_allclose(p, p_ref, atol=1e-9)
        np.testing.assert_allclose(v, v_ref, atol=1e-9)
    assert braking > 50  # the case this test is about did occur


def test_the_feed_solver_gives_a_region_corner_its_wanted_removal():
    """A map made by a schedule that dwells up to 2.9 times as long at one corner of the region.

    The chords at a corner cover a quarter of their footprint's worth of region points, those
    at an edge half: the fit must hold their dwell as loosely as an inner chord's, or the
    corner gets less than it needs round after round (models.dwell._chord_norms). Solved as the
    cell's last passes are, with over-removal weighted 10 times; scaled to the mean chord, the
    regularisation left the corner 8 % short on average and 12 % at worst.
    """
    a, pts, chains = _plate_problem()
    lo, hi = np.full(a.shape[1], 0.3), np.full(a.shape[1], 3.0)
    _, x1, _, y1 = REGION
    col = a.tocsc()
    centre = np.array(  # where each chord removes: the depth-weighted centre of its column
        [
            np.average(
                pts[col.indices[col.indptr[j] : col.indptr[j + 1]], :2],
                axis=0,
                weights=col.data[col.indptr[j] : col.indptr[j + 1]],
            )
            if col.indptr[j + 1] > col.indptr[j]
            else [1e6, 1e6]
            for j in range(a.shape[1])
        ]
    )
    g_true = 1.0 + 1.9 * np.exp(-0.5 * (np.linalg.norm(centre - [x1, y1], axis=1) / 12.0) ** 2)
    b = a @ g_true
    g = solve_dwell(DwellProblem(a, np.zeros(len(b)), b, np.ones(len(b)), lo, hi, chains), over_weight=10.0)
    err = (a @ g - b) / b
    corner = np.linalg.norm(pts[:, :2] - [x1, y1], axis=1) < 10.0
    assert b[corner].mean() > 1.5 * np.median(b)
    assert np.abs(err[corner]).max() < 0.04
    assert np.sqrt(np.mean(err**2)) < 0.01
