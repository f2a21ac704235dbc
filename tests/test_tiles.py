"""Zones that tile a region: strips of whole raster lines whose excess the feed can shape."""

import numpy as np

from models.tiles import excess_ratio, tile_region


def _region():
    u, v = np.meshgrid(np.arange(0.0, 160.01, 2.0), np.arange(0.0, 120.01, 2.0), indexing="ij")
    return np.column_stack([u.ravel(), v.ravel()])


def test_tiles_hold_every_point_once_and_keep_the_ratio():
    uv = _region()
    excess = 0.3 + 1.2 * uv[:, 0] / 160.0  # 0.3 to 1.5 mm across the lines: ratio 5
    tiles = tile_region(uv, excess, 2.0, 40.0, 0.0, 12.2, axes=(0,))
    members = np.sort(np.concatenate([t.members for t in tiles]))
    assert np.array_equal(members, np.arange(len(uv)))
    assert len(tiles) >= 2
    assert all(t.ratio <= 2.0 or t.hi_mm[0] - t.lo_mm[0] < 80.0 for t in tiles)
    for t in tiles:
        assert excess_ratio(excess[t.members], 0.025) == t.ratio


def test_strip_borders_fall_between_raster_lines():
    uv = _region()
    excess = 0.3 + 1.2 * uv[:, 0] / 160.0
    origin, spacing = -3.0, 12.2
    tiles = tile_region(uv, excess, 1.5, 30.0, origin, spacing, axes=(0,))
    for t in tiles[1:]:
        k = (t.lo_mm[0] - origin) / spacing
        assert abs(k - round(k)) < 1e-9  # a border between lines of the common grid


def test_an_even_region_stays_one_zone():
    uv = _region()
    tiles = tile_region(uv, np.full(len(uv), 0.8), 2.0, 40.0, 0.0, 12.2)
    assert len(tiles) == 1 and tiles[0].ratio == 1.0
