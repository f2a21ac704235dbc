"""Abutting zones: their rasters continue the region's line grid, so coverage is even across the border."""

import numpy as np
import pytest

from cell.dwell_round import pass_table, zone_chords
from controllers.raster import RasterConfig, line_spacing_mm, plan_zone
from models.field import ThicknessField
from models.footprint import DiscGeometry
from models.surface import plate_mesh


@pytest.mark.parametrize("force_n", [20.0, 40.0, 65.0])
def test_two_abutting_zones_are_even_across_their_border(force_n):
    """Two strips of one region, each ground once with its own raster at the same (F, Rs, Ms):
    across the border the removal (averaged over one line spacing) stays within 2 % of the depth
    of the zones' interiors."""
    mesh = plate_mesh(200.0, 120.0, 1.5)
    field = ThicknessField.from_mesh(mesh, 3.0)
    v = mesh.vertices
    spacing = line_spacing_mm(RasterConfig())
    origin = 100.0 - 4 * spacing  # a line border of the region's grid lies at the zones' border, u = 100
    region = (v[:, 0] >= 40.0) & (v[:, 0] <= 160.0) & (v[:, 1] >= 10.0) & (v[:, 1] <= 110.0)
    rows = np.full(len(v), -1)
    rows[region] = np.arange(region.sum())
    table = pass_table(force_n, 350.0, 6.0, 0.85, DiscGeometry())
    removal = np.zeros(region.sum())
    for lo, hi in ((40.0, 100.0), (100.0, 160.0)):
        zone = np.flatnonzero(region & (v[:, 0] >= lo) & (v[:, 0] < hi))
        path = plan_zone(mesh, 0, zone, RasterConfig(grid_origin_mm=origin))
        chords = zone_chords(path, field, table, 1e-4, rows, int(region.sum()))
        removal += chords.columns @ np.ones(chords.columns.shape[1])
    u, w = v[region, 0], v[region, 1]
    mid = (w > 40.0) & (w < 80.0)

    def band(c):  # mean removal over one line spacing centred on u = c
        sel = mid & (np.abs(u - c) <= 0.5 * spacing)
        return removal[sel].mean()

    interior = np.mean([band(c) for c in (70.0, 130.0)])
    for c in np.arange(100.0 - spacing, 100.0 + spacing + 0.1, 0.25 * spacing):
        assert abs(band(c) - interior) <= 0.02 * interior


def test_the_next_round_takes_the_raster_phase_that_cancels_the_ripple_left():
    """After a pass at phase -1/4 (of four phases a quarter spacing apart) has left its line
    ripple, the phase half a spacing away is chosen: its ripple's first harmonic cancels it."""
    from cell.episode_plan import raster_phases
    from cell.region_run import best_phase
    from models.gauge_map import smoothing_operator

    mesh = plate_mesh(200.0, 120.0, 1.5)
    field = ThicknessField.from_mesh(mesh, 3.0)
    v = mesh.vertices
    region = (v[:, 0] >= 40.0) & (v[:, 0] <= 160.0) & (v[:, 1] >= 10.0) & (v[:, 1] <= 110.0)
    rows = np.full(len(v), -1)
    rows[region] = np.arange(region.sum())
    table = pass_table(65.0, 350.0, 6.0, 0.85, DiscGeometry())
    zone = np.flatnonzero(region)
    phases = raster_phases(4)
    uniform = []
    for ph in phases:
        path = plan_zone(mesh, 0, zone, RasterConfig(phase=ph, grid_origin_mm=40.0))
        chords = zone_chords(path, field, table, 1e-4, rows, int(region.sum()))
        uniform.append(chords.columns @ np.ones(chords.columns.shape[1]))
    smooth = smoothing_operator(v[region, :2], 0.6 * line_spacing_mm(RasterConfig()))
    inner = (v[region, 0] > 60.0) & (v[region, 0] < 140.0)
    left = uniform[0] - smooth @ uniform[0]
    assert np.sqrt(np.mean(left[inner] ** 2)) > 0.005 * uniform[0][inner].mean()  # there is a ripple to cancel
    assert best_phase(left, uniform, smooth, inner) == 2  # half a spacing from phase 0
    assert best_phase(np.zeros_like(left), uniform, smooth, inner) in range(4)
