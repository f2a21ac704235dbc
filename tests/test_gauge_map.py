"""The gauge map of a region: grid points up to the edges, interpolation, and the per-point filter."""

import numpy as np
import pytest

from models.gauge_filter import ThicknessFilter
from models.gauge_map import grid_points, interpolate, planning_points, smoothing_operator


def _region():
    u, v = np.meshgrid(np.arange(0.0, 160.01, 2.0), np.arange(0.0, 120.01, 2.0), indexing="ij")
    return np.column_stack([u.ravel(), v.ravel()])


def test_gauge_points_reach_the_edges_at_most_a_grid_apart():
    uv = _region()
    idx = grid_points(uv, 20.0)
    pts = uv[idx]
    for a, top in ((0, 160.0), (1, 120.0)):  # the edge rows themselves are read
        assert pts[:, a].min() == 0.0 and pts[:, a].max() == top
    inset = uv[grid_points(uv, 20.0, 4.0)]
    assert inset[:, 0].min() == 4.0 and inset[:, 0].max() == 156.0 and inset[:, 1].max() == 116.0
    for a in (0, 1):
        assert np.diff(np.unique(pts[:, a])).max() <= 20.0 + 2.0  # nearest vertex to each node
    finer = grid_points(uv, 10.0)
    assert len(finer) > 3 * len(idx)


@pytest.mark.parametrize("method", ["rbf", "linear"])
def test_interpolation_reproduces_a_linear_field(method):
    uv = _region()
    idx = grid_points(uv, 20.0)
    field = 1.5 + 0.004 * uv[:, 0] - 0.002 * uv[:, 1]
    est = interpolate(uv[idx], field[idx], uv, method)
    hull = np.all((uv >= uv[idx].min(axis=0)) & (uv <= uv[idx].max(axis=0)), axis=1)
    assert np.abs(est - field)[hull].max() < 1e-6  # linear: the nearest reading outside the points' hull


def test_the_point_filter_averages_the_gauge_noise_over_passes():
    """Uniform passes over a zone with persistent point offsets: the filter beats one reading."""
    rng = np.random.default_rng(0)
    truth = 2.0 + rng.normal(0.0, 0.01, 30)
    sigma = 0.005
    f = ThicknessFilter(truth + rng.normal(0.0, sigma, 30), sigma)
    for _ in range(8):
        truth = truth - 0.1 * (1.0 + 0.03 * rng.standard_normal(30))  # 3 % from point to point
        f.predict(np.full(30, 0.1))
        f.update(truth + rng.normal(0.0, sigma, 30))
    est = f.x
    err_filter = np.sqrt(np.mean((est - truth) ** 2))
    # steady state with 3 % point-to-point variation of a 0.1 mm pass: about 0.66 sigma
    assert err_filter < 0.75 * sigma


def test_smoothing_keeps_a_constant_and_removes_line_ripple():
    uv = _region()
    s = smoothing_operator(uv, 7.3)
    assert np.allclose(s @ np.ones(len(uv)), 1.0)
    ripple = np.cos(2 * np.pi * uv[:, 0] / 12.2)
    inner = (uv[:, 0] > 30) & (uv[:, 0] < 130)
    assert np.abs((s @ ripple)[inner]).max() < 0.03


def test_planning_points_thin_a_dense_region_and_keep_a_coarse_one_whole():
    coarse = _region()  # 2 mm spacing
    areas = np.full(len(coarse), 4.0)
    kept, a = planning_points(coarse, areas, 1.0, np.array([5, 17]))
    assert np.array_equal(kept, np.arange(len(coarse))) and np.array_equal(a, areas)
    u, v = np.meshgrid(np.arange(0.0, 40.0, 0.25), np.arange(0.0, 30.0, 0.25), indexing="ij")
    dense = np.column_stack([u.ravel(), v.ravel()])
    areas = np.full(len(dense), 0.0625)
    gauge = np.array([0, 1, 2, 777])  # three of them in one square: all stay
    kept, a = planning_points(dense, areas, 1.0, gauge)
    assert set(gauge) <= set(kept.tolist())
    assert 40 * 30 <= len(kept) <= 40 * 30 + len(gauge)  # one per square, and the gauge points
    assert a.sum() == pytest.approx(areas.sum(), rel=1e-12) and a.min() > 0.0
    cells = {tuple(c) for c in np.floor(dense[kept]).astype(int).tolist()}
    assert len(cells) == 40 * 30  # every square is represented
