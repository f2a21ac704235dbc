"""The gauge map of a region: grid points up to the edges, interpolation, and the per-point filter."""

import numpy as np
import pytest

from models.gauge import measure
from models.gauge_filter import ThicknessFilter
from models.gauge_map import (
    grid_points,
    interpolate,
    interpolation_weights,
    kriging_fit,
    planning_points,
    smoothing_operator,
)
from models.spray import SprayModel, spray_field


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


@pytest.mark.parametrize("method", ["kriging", "rbf", "linear"])
def test_interpolation_reproduces_a_linear_field(method):
    uv = _region()
    idx = grid_points(uv, 20.0)
    field = 1.5 + 0.004 * uv[:, 0] - 0.002 * uv[:, 1]
    est = interpolate(uv[idx], field[idx], uv, method)
    hull = np.all((uv >= uv[idx].min(axis=0)) & (uv <= uv[idx].max(axis=0)), axis=1)
    assert np.abs(est - field)[hull].max() < 1e-6  # linear: the nearest reading outside the points' hull


def test_kriging_maps_a_sprayed_coat_closer_to_the_truth_than_the_thin_plate_spline():
    """A sprayed coat (Gaussian build differences, models.spray) read on a 20 mm grid with gauge noise.

    Kriging is the best linear predictor of such a field once its covariance is known; fitted
    from the 63 readings alone it must beat the spline in rms and in the tail that decides
    whether a point between the readings ends below the target (the map's largest overestimate).
    """
    uv = _region()
    idx = grid_points(uv, 20.0)
    errors = {"kriging": [], "rbf": []}
    for seed in range(4):
        rng = np.random.default_rng(seed)
        truth = spray_field(uv, (2.12, 3.37), rng, SprayModel(build_length_mm=50.0))
        readings = measure(truth[idx], rng, 0.005)
        krig = interpolate(uv[idx], readings, uv, "kriging", 0.005) - truth
        tps = interpolate(uv[idx], readings, uv, "rbf") - truth
        assert krig.std() < tps.std()
        errors["kriging"].append(krig)
        errors["rbf"].append(tps)
        fit = kriging_fit(uv[idx], readings, 0.005)
        assert 25.0 < fit.length_mm < 100.0  # the coat's build length is 50 mm
        assert fit.noise_mm == 0.005
    pooled = {m: np.concatenate(e) for m, e in errors.items()}
    assert pooled["kriging"].std() < 0.85 * pooled["rbf"].std()
    assert np.quantile(pooled["kriging"], 0.999) < 0.9 * np.quantile(pooled["rbf"], 0.999)


def test_interpolation_weights_are_the_interpolation_as_a_matrix():
    uv = _region()
    idx = grid_points(uv, 20.0)
    rng = np.random.default_rng(4)
    y = 2.0 + 0.1 * np.sin(uv[idx, 0] / 30.0) + rng.normal(0.0, 0.005, len(idx))
    for method in ("kriging", "rbf", "linear", "nearest"):
        w = interpolation_weights(uv[idx], y, uv, method, 0.005)
        assert w.shape == (len(uv), len(idx))
        assert np.allclose(w @ y, interpolate(uv[idx], y, uv, method, 0.005), atol=1e-12)
        assert np.allclose(w.sum(axis=1), 1.0, atol=1e-9)  # a constant field stays constant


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
