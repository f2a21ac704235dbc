"""Per-vertex thickness field, substrate clamp, bucket index and gauge."""

import numpy as np
import pytest

from models.errors import ConfigError
from models.field import ThicknessField
from models.footprint import contact_footprint
from models.gauge import gauge_points, measure
from models.removal import StrokeTable
from models.surface import VertexIndex, plate_mesh


def test_index_query_returns_every_vertex_in_the_box():
    rng = np.random.default_rng(0)
    v = rng.uniform(0, 100, (20000, 3))
    index = VertexIndex(v, 4.0)
    lo, hi = np.array([20.0, 30.0, 10.0]), np.array([35.0, 41.0, 60.0])
    got = set(index.query_box(lo, hi).tolist())
    inside = np.flatnonzero(np.all((v >= lo) & (v <= hi), axis=1))
    assert set(inside.tolist()) <= got
    assert len(got) < 0.2 * len(v)  # only nearby buckets are visited


def test_stroke_touches_only_vertices_under_the_swept_footprint():
    field = ThicknessField.from_mesh(plate_mesh(200, 200, 1.0), 1.0)
    table = StrokeTable.build(contact_footprint(40.0), 1e-4, 1.0, 400.0, 5.0)
    field.apply_stroke(table, [50, 100, 0], [150, 100, 0], [0, 0, 1])
    changed = field.vertices_mm[field.thickness_mm < 1.0]
    assert changed[:, 0].min() > 50 - 12 and changed[:, 0].max() <= 150.0 + 1e-9
    assert np.abs(changed[:, 1] - 100).max() < 20.0


def test_grinding_below_zero_is_clamped_at_the_substrate_with_an_event():
    field = ThicknessField.from_mesh(plate_mesh(100, 60, 1.0), 0.002)
    table = StrokeTable.build(contact_footprint(60.0), 5e-4, 1.0, 600.0, 2.0)
    removed = field.apply_stroke(table, [10, 30, 0], [90, 30, 0], [0, 0, 1])
    assert field.thickness_mm.min() == 0.0
    assert len(field.events) == 1 and field.events[0].lost_depth_mm > 0
    assert removed == pytest.approx(0.002 * field.areas_mm2[field.events[0].vertices].sum(), rel=0.2)


def test_field_refuses_negative_thickness():
    with pytest.raises(ConfigError, match="thickness_mm must be finite and >= 0"):
        ThicknessField.from_mesh(plate_mesh(10, 10, 1.0), -0.1)


def test_gauge_points_lie_on_a_20_mm_grid_per_zone():
    mesh = plate_mesh(119, 39, 1.0)
    zone = (mesh.vertices[:, 0] >= 60).astype(int)
    pts = gauge_points(mesh.vertices, zone)
    assert len(pts[0]) == 3 * 2 and len(pts[1]) == 3 * 2
    p = mesh.vertices[pts[0]]
    assert np.allclose(np.unique(p[:, 0]), [10, 30, 50])  # nearest the voxel centres
    assert np.allclose(np.unique(p[:, 1]), [10, 30])
    readings = measure(np.full(1000, 1.0), np.random.default_rng(1), 0.005)
    assert readings.std() == pytest.approx(0.005, rel=0.15)


def test_index_query_of_any_box_holds_the_vertices_inside_and_only_those_of_nearby_buckets():
    rng = np.random.default_rng(1)
    v = rng.uniform(0, 100, (30000, 3))
    index = VertexIndex(v, 4.0)
    for _ in range(200):
        lo = rng.uniform(-20, 110, 3)
        hi = lo + rng.uniform(0, 30, 3)
        got = index.query_box(lo, hi)
        inside = np.flatnonzero(np.all((v >= lo) & (v <= hi), axis=1))
        assert set(inside.tolist()) <= set(got.tolist())
        near = np.all((v >= np.maximum(lo, index.origin) - 4.0) & (v <= hi + 4.0), axis=1)
        assert np.all(near[got])  # every answer lies within one bucket of the box
        assert len(np.unique(got)) == len(got)
    assert index.query_box([np.nan, 0, 0], [1, 1, 1]).size == 0


@pytest.mark.parametrize("min_vertices", [20_000, pytest.param(1_000_000, marks=pytest.mark.slow)])
def test_curvature_of_a_cylinder_is_one_over_its_radius_on_coarse_and_dense_meshes(min_vertices):
    from models.cabin import cabin_mesh
    from models.field import SHAPE_POINTS

    mesh = cabin_mesh(1000.0, 400.0, 30.0, min_vertices=min_vertices)
    field = ThicknessField.from_mesh(mesh, 1.0)
    apex = int(np.argmax(field.vertices_mm[:, 2] - np.abs(field.vertices_mm[:, 0])))
    n = field.normals[apex]
    s = field.shape_operator(apex, n)
    axis = np.array([1.0, 0.0, 0.0])  # along the cylinder axis: no curvature
    hoop = np.cross(n, axis)
    assert abs(axis @ s @ axis) < 2e-5 and hoop @ s @ hoop == pytest.approx(1e-3, rel=0.02)
    assert field.shape_operator(apex, n) is s  # cached on the field
    window = field.index.query_box(field.vertices_mm[apex] - 8.0, field.vertices_mm[apex] + 8.0)
    assert (len(window) > SHAPE_POINTS) == (min_vertices > 100_000)  # the dense mesh's window is thinned
