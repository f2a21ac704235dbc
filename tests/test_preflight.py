"""Preflight: a coat the cell's limits cannot bring into band fails before any motion, naming region and reason."""

import dataclasses
import re

import numpy as np
import pytest

from cell.episode import Episode
from cell.episode_config import load_episode_config
from cell.preflight import SHAPE_RATIO, check_zone
from models.errors import ConfigError
from models.tiles import Tile


def test_an_allowance_beyond_the_pass_limit_fails_while_planning():
    """TR-42A on P800 takes at most ~0.12 mm a pass: 2 mm of allowance cannot fit 6 passes."""
    cfg = load_episode_config(None, max_passes=6, cabin_vertices=20_000)
    thick = dataclasses.replace(cfg.regions[1], coating="TR-42A", grit=800, target_mm=0.5, thickness_mm=(2.4, 2.6))
    cfg = dataclasses.replace(cfg, regions=(cfg.regions[0], thick))
    with pytest.raises(ConfigError) as err:
        Episode(cfg, progress=False)
    msg = str(err.value)
    assert msg.startswith("region 'B' cannot be ground into band within max_passes = 6")
    assert "needs at least" in msg and "TR-42A with P800" in msg
    assert re.search(r"its largest allowance \d\.\d{3} mm \(at axial -?\d+ mm, arc -?\d+ mm\) needs", msg), msg


def test_a_strip_whose_excess_the_feed_cannot_shape_is_refused():
    uv = np.column_stack([np.linspace(0, 40, 50), np.zeros(50)])
    region = type("R", (), {"name": "A"})()
    tile = Tile((0.0, 0.0), (40.0, 120.0), np.arange(50), SHAPE_RATIO + 1.0)
    with pytest.raises(ConfigError, match=r"region 'A', zone strip at axial 0 to 40 mm cannot be ground into band: "):
        check_zone(region, tile, uv, np.ones(50, bool))
    ok = Tile((0.0, 0.0), (40.0, 120.0), np.arange(50), 2.0)
    with pytest.raises(ConfigError, match="holds no gauge point"):
        check_zone(region, ok, uv, np.zeros(50, bool))
    check_zone(region, ok, uv, np.ones(50, bool))


def test_a_strip_on_a_user_mesh_is_named_by_its_extent_in_the_mesh_frame():
    uv = np.column_stack([np.linspace(0, 40, 50), np.zeros(50)])
    xyz = np.column_stack([np.linspace(-12.0, 30.0, 50), np.full(50, 5.2), np.linspace(-1.2, -0.2, 50)])
    region = type("R", (), {"name": "A"})()
    tile = Tile((0.0, 0.0), (40.0, 120.0), np.arange(50), SHAPE_RATIO + 1.0)
    with pytest.raises(ConfigError) as err:
        check_zone(region, tile, uv, np.ones(50, bool), xyz, "part.stl")
    assert str(err.value).startswith(
        "region 'A', zone strip over x -12 to 30, y 5 to 5, z -1 to 0 mm in the frame of mesh file 'part.stl' "
        "cannot be ground into band: its excess over the band's middle varies"
    )
    with pytest.raises(ConfigError, match=r"^region 'A', zone strip over x -12 to 30, .* holds no gauge point"):
        check_zone(region, Tile((0.0, 0.0), (40.0, 120.0), np.arange(50), 2.0), uv, np.zeros(50, bool), xyz, "p.stl")
