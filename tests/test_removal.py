"""Removal physics: Preston integral, monotonicity, footprint and zone-pass table."""

import itertools

import numpy as np
import pytest

from models.field import ThicknessField
from models.footprint import DiscGeometry, contact_footprint
from models.removal import StrokeTable, preston_rate
from models.surface import plate_mesh
from models.zone_pass import ZonePassModel

FLAT = DiscGeometry(tilt_deg=0.0)


def test_preston_rate_is_linear_law_at_exponent_one():
    assert preston_rate(2e-4, 0.5, 800.0, 1.0) == pytest.approx(2e-4 * 0.5 * 800.0)
    assert preston_rate(2e-4, 0.25, 800.0, 0.5) == pytest.approx(2e-4 * 0.5 * 800.0)


def test_flat_disc_pressure_is_uniform_and_carries_the_force():
    fp = contact_footprint(40.0, FLAT, resolution=(160, 160))
    inside = fp.pressure_mpa[fp.pressure_mpa > 0]
    assert fp.pressure_mpa.sum() * fp.cell_area_mm2 == pytest.approx(40.0, rel=1e-9)
    assert np.ptp(inside) < 1e-12
    assert inside[0] == pytest.approx(40.0 / (np.pi * 25.0**2), rel=0.02)


def test_preston_integral_equals_analytic_volume_on_flat_plate():
    k, force, rpm, feed = 1e-4, 40.0, 300.0, 5.0
    field = ThicknessField.from_mesh(plate_mesh(200, 100, 0.5), 1.0, index_cell_mm=5.0)
    table = StrokeTable.build(contact_footprint(force, FLAT, resolution=(200, 200)), k, 1.0, rpm, feed)
    # the whole footprint stays on the plate: 30 mm .. 170 mm along x
    removed = field.apply_stroke(table, [30.0, 50.0, 0.0], [170.0, 50.0, 0.0], [0, 0, 1])
    omega = 2 * np.pi * rpm / 60
    p = force / (np.pi * 25.0**2)
    # volume rate of k p omega r over the disc: k p omega 2 pi R^3 / 3
    analytic = k * p * omega * 2 * np.pi * 25.0**3 / 3 * (140.0 / feed)
    assert removed == pytest.approx(analytic, rel=0.01)


def test_centre_line_depth_matches_kp_f_omega_over_pi_v():
    k, force, rpm, feed = 1e-4, 40.0, 300.0, 5.0
    field = ThicknessField.from_mesh(plate_mesh(100, 100, 0.5), 1.0)
    table = StrokeTable.build(contact_footprint(force, FLAT, resolution=(200, 200)), k, 1.0, rpm, feed)
    field.apply_stroke(table, [-30.0, 50.0, 0.0], [130.0, 50.0, 0.0], [0, 0, 1])
    depth = 1.0 - field.thickness_mm.reshape(201, 201)[100, 100]
    assert depth == pytest.approx(k * force * 2 * np.pi * rpm / 60 / (np.pi * feed), rel=0.01)


def test_stroke_split_into_steps_equals_one_stroke():
    table = StrokeTable.build(contact_footprint(40.0), 1e-4, 0.8, 400.0, 6.0)
    a = ThicknessField.from_mesh(plate_mesh(80, 60, 1.0), 1.0)
    b = ThicknessField.from_mesh(plate_mesh(80, 60, 1.0), 1.0)
    va = a.apply_stroke(table, [10, 30, 0], [70, 30, 0], [0, 0, 1])
    xs = np.linspace(10, 70, 41)
    vb = sum(b.apply_stroke(table, [x0, 30, 0], [x1, 30, 0], [0, 0, 1]) for x0, x1 in itertools.pairwise(xs))
    assert vb == pytest.approx(va, rel=1e-9)
    np.testing.assert_allclose(a.thickness_mm, b.thickness_mm, atol=1e-12)


def test_removal_strictly_increases_with_force_and_spindle_and_decreases_with_feed():
    zone = ZonePassModel(12.0)
    f = np.linspace(15, 65, 26)
    d_f = zone.depth_mm(1e-4, f, 350.0, 6.0, 0.8)
    d_rs = zone.depth_mm(1e-4, 40.0, np.linspace(100, 600, 26), 6.0, 0.8)
    d_ms = zone.depth_mm(1e-4, 40.0, 350.0, np.linspace(2, 10, 26), 0.8)
    assert np.all(np.diff(d_f) > 0) and np.all(np.diff(d_rs) > 0) and np.all(np.diff(d_ms) < 0)
    # the same holds for the direct stroke integral the cell uses
    direct = [StrokeTable.build(contact_footprint(x), 1e-4, 0.8, 350.0, 6.0).zone_depth_mm(12.0) for x in (15, 40, 65)]
    assert direct[0] < direct[1] < direct[2]


@pytest.mark.parametrize(
    "force,rpm,feed,a", [(15, 100, 10, 0.65), (40, 350, 6, 1.0), (65, 600, 2, 0.7), (27, 480, 3.3, 0.92)]
)
def test_zone_table_equals_direct_stroke_integral(force, rpm, feed, a):
    zone = ZonePassModel(12.0)
    direct = StrokeTable.build(contact_footprint(force), 1.3e-4, a, rpm, feed).zone_depth_mm(12.0)
    assert zone.depth_mm(1.3e-4, force, rpm, feed, a) == pytest.approx(direct, rel=3e-3)


def test_tilted_footprint_is_a_rim_crescent_narrower_on_convex_surface():
    flat = contact_footprint(40.0)
    convex = contact_footprint(40.0, curvature_cross_1_mm=1 / 400)
    pressed_u = flat.u_mm[flat.pressure_mpa.max(axis=1) > 0]
    assert pressed_u.max() <= 0.0 and pressed_u.min() > -12.0  # pressed rim, not whole disc
    assert 25.0 < flat.width_mm < 45.0
    assert convex.width_mm < flat.width_mm and convex.indentation_mm > flat.indentation_mm


def test_stepping_along_a_cached_line_equals_one_stroke():
    table = StrokeTable.build(contact_footprint(30.0, curvature_cross_1_mm=1 / 800), 1e-4, 0.7, 300.0, 4.0)
    a = ThicknessField.from_mesh(plate_mesh(80, 60, 0.7), 1.0)
    b = ThicknessField.from_mesh(plate_mesh(80, 60, 0.7), 1.0)
    start, end, n = [10, 25, 0], [70, 35, 0], [0, 0, 1]
    va = a.apply_stroke(table, start, end, n)
    line = b.line(start, end, n, table)
    s = np.linspace(0, line.length, 57)
    vb = sum(line.advance(table, s0, s1) for s0, s1 in itertools.pairwise(s))
    assert vb == pytest.approx(va, rel=1e-9)
    np.testing.assert_allclose(a.thickness_mm, b.thickness_mm, atol=1e-12)
