"""Raster planning over zones on the cabin mesh, and zoning from the measurement."""

import numpy as np
import pytest

from controllers.raster import KIND_GRIND, RasterConfig, line_spacing_mm, plan_zone
from models.cabin import cabin_mesh
from models.footprint import contact_footprint
from models.gauge import measure
from models.zoning import CoatedRegion, removal_zones, sprayed_thickness


@pytest.fixture(scope="module")
def mesh():
    return cabin_mesh(1000.0, 400.0, 30.0, min_vertices=20_000)


def _zone(mesh, x0, x1, y0, y1):
    v = mesh.vertices
    return np.flatnonzero((v[:, 0] >= x0) & (v[:, 0] <= x1) & (v[:, 1] >= y0) & (v[:, 1] <= y1))


@pytest.mark.parametrize("overlap", [0.3, 0.58])
def test_raster_lines_cover_the_zone_with_the_requested_overlap(mesh, overlap):
    cfg = RasterConfig(overlap=overlap)
    zv = _zone(mesh, -90, -20, -80, 40)
    path = plan_zone(mesh, 0, zv, cfg)
    width = contact_footprint(15.0).width_mm
    assert path.spacing_mm == pytest.approx(width * (1 - overlap))
    offsets = np.array([ln.offset_mm for ln in path.lines])
    assert np.allclose(np.diff(np.sort(offsets)), path.spacing_mm)
    # every zone vertex lies under the footprint band of some line: within W/2 across it and
    # inside the line's extent along it (lines are arcs at x = offset on this mesh)
    v = mesh.vertices[zv]
    gap = np.abs(v[:, 0][:, None] - offsets[None, :])
    owner = np.argmin(gap, axis=1)
    assert gap.min(axis=1).max() <= width / 2
    lead = RasterConfig().lead_mm - RasterConfig().ramp_mm  # full force beyond the line ends
    for i, ln in enumerate(path.lines):
        y = v[owner == i, 1]
        assert ln.points_mm[:, 1].min() - lead <= y.min() and y.max() <= ln.points_mm[:, 1].max() + lead


def test_lines_run_in_snake_order_with_one_tilt_and_leads(mesh):
    path = plan_zone(mesh, 3, _zone(mesh, -90, -20, -80, 40))
    feeds = np.array([ln.tangents[len(ln.tangents) // 2] for ln in path.lines])
    assert np.all(np.einsum("ij,ij->i", feeds[1:], feeds[:-1]) < 0)  # alternate feed sense
    grind = path.kinds == KIND_GRIND
    tilt = path.x_axes[grind]
    assert np.all(tilt @ tilt[0] > 0.9)  # one tilt direction over the zone
    assert path.zone == 3
    height = np.einsum("ij,ij->i", path.points_mm - path.points_mm[grind][0], path.normals)
    assert height.max() > 20.0  # approach and retract at clearance


def test_spacing_uses_the_narrowest_footprint():
    assert line_spacing_mm(RasterConfig(overlap=0.5)) == pytest.approx(contact_footprint(15.0).width_mm / 2)


def test_zones_have_near_equal_allowance_below_the_spread_limit(mesh):
    region = CoatedRegion("A", "TR-52", 1.2, 320, (1.77, 3.16), ((-180, -150, 900), (0, 100, 1100)))
    rv = region.vertices(mesh.vertices)
    rng = np.random.default_rng(4)
    thickness = np.zeros(len(mesh.vertices))
    thickness[rv] = sprayed_thickness(mesh.vertices[rv], region, rng, patches=3)
    measured = measure(thickness, rng, 0.005)
    zones = removal_zones(mesh.vertices, region, rv, measured, max_spread_mm=0.025)
    assert len(zones) >= 3
    covered = np.concatenate([z.vertices for z in zones])
    assert np.array_equal(np.sort(covered), np.sort(rv))  # every region vertex in exactly one zone
    for z in zones:
        assert z.spread_mm <= 0.025
        assert len(z.gauge) >= 1
