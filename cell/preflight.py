"""Preflight of a coated region: can the cell's limits bring its coat into band at all?

Checked on the gauge readings before any motion, each failure a ConfigError that names the
region and the reason (the reach checks of the raster come after, in controllers.ik):
  * the region is narrower than two raster line spacings (no raster covers it evenly);
  * a reading lies below the target already (no grinding can add coating);
  * its largest allowance needs more passes than ``max_passes`` allows to reach the band even at
    the strongest setting (F 65 N, Rs 600 rpm, Ms 2 mm/s on a broken-in paper, catalogue
    nominal; a real approach takes a few more, so this refuses only what is out of reach);
  * its gentlest pass (F 15 N, Rs 100 rpm, Ms 10 mm/s) removes more than the band is wide,
    so the last pass cannot land in it;
  * a zone strip that cannot be cut narrower holds an excess that varies more than the feed
    range can shape in one pass (removal scales as 1 / feed: 10 / 2 = 5:1), or no gauge point.

A point or strip is named in the coordinates the episode file gives its regions in
(cell.part.point_words): axial and arc on the generated section, the mesh's own x, y, z on a
user mesh (``episode.mesh``), where axial and arc do not exist.
"""

from __future__ import annotations

import math

import numpy as np

from cell.part import point_words, span_words
from models.errors import ConfigError
from models.process import BAND_MM, FEED_RANGE_MM_S, FORCE_RANGE_N, SPINDLE_RANGE_RPM
from models.sandpaper import SandpaperState, work_for_usage_kj
from models.tiles import Tile

SHAPE_RATIO = FEED_RANGE_MM_S[1] / FEED_RANGE_MM_S[0]
"""Largest ratio of removal along a line that the feed range can shape in one pass [-]."""


def check_region(r, uv_mm, gauge_mm, readings_mm, zone_model, cfg, spacing_mm: float) -> None:
    """Raise ConfigError if the region's coat cannot be ground into band with the cell's limits.

    Args:
        r: The region (cell.episode_config.RegionSpec).
        uv_mm: Surface coordinates of its vertices [mm], (M, 2).
        gauge_mm: Its gauge points in the part's frame [mm], (G, 3) (named in the messages).
        readings_mm: The first gauge readings [mm], (G,).
        zone_model: The zone pass model (models.zone_pass.ZonePassModel).
        cfg: The episode config (its max_passes, paper conditioning, catalogue and mesh).
        spacing_mm: Raster line spacing [mm].
    """
    name = f"region {r.name!r}"
    across = float(np.ptp(uv_mm[:, 0]))
    if across < 2.0 * spacing_mm:
        raise ConfigError(
            f"{name} cannot be ground into band: it is {across:.0f} mm across the raster lines, "
            f"less than two line spacings ({2.0 * spacing_mm:.0f} mm)"
        )
    allowance = np.asarray(readings_mm) - r.target_mm
    low = int(np.argmin(allowance))
    if allowance[low] < 0.0:
        raise ConfigError(
            f"{name} cannot be ground into band: the gauge reads {readings_mm[low]:.3f} mm at "
            f"{point_words(gauge_mm[low], cfg.mesh)}, below the target {r.target_mm:g} mm"
        )
    cat = cfg.loaded_catalogue()
    paper = SandpaperState(r.grit, cfg.paper_conditioning_s, float(work_for_usage_kj(cfg.paper_conditioning_s)))
    k = cat.preston_k(r.coating, r.grit) * paper.capability(cat.sandpaper(r.grit), cat.coating(r.coating))
    a = cat.pressure_exponent(r.coating, r.grit)
    strongest = float(zone_model.depth_mm(k, FORCE_RANGE_N[1], SPINDLE_RANGE_RPM[1], FEED_RANGE_MM_S[0], a))
    gentlest = float(zone_model.depth_mm(k, FORCE_RANGE_N[0], SPINDLE_RANGE_RPM[0], FEED_RANGE_MM_S[1], a))
    high = int(np.argmax(allowance))
    need = math.ceil(max(allowance[high] - BAND_MM, 0.0) / strongest)
    if need > cfg.max_passes:
        raise ConfigError(
            f"{name} cannot be ground into band within max_passes = {cfg.max_passes}: its largest allowance "
            f"{allowance[high]:.3f} mm (at {point_words(gauge_mm[high], cfg.mesh)}) needs at least {need} passes "
            f"even at the strongest setting ({FORCE_RANGE_N[1]:g} N, {SPINDLE_RANGE_RPM[1]:g} rpm, "
            f"{FEED_RANGE_MM_S[0]:g} mm/s: {1e3 * strongest:.0f} um per pass on {r.coating} with P{r.grit})"
        )
    if gentlest > BAND_MM:
        raise ConfigError(
            f"{name} cannot be ground into band: even the gentlest pass ({FORCE_RANGE_N[0]:g} N, "
            f"{SPINDLE_RANGE_RPM[0]:g} rpm, {FEED_RANGE_MM_S[1]:g} mm/s) removes {1e3 * gentlest:.0f} um on "
            f"{r.coating} with P{r.grit}, more than the {1e3 * BAND_MM:.0f} um band"
        )


def check_zone(
    r, tile: Tile, uv_mm: np.ndarray, gauge_mask: np.ndarray, vertices_mm=None, mesh: str | None = None
) -> None:
    """Raise ConfigError if a zone strip cannot be shaped in one pass or holds no gauge point.

    Args:
        r: The region.
        tile: The zone strip (models.tiles.Tile).
        uv_mm: Surface coordinates of the region's vertices [mm], (M, 2).
        gauge_mask: Which of the region's vertices are gauge points, (M,).
        vertices_mm: The region's vertices in the part's frame [mm], (M, 3); needed on a user mesh.
        mesh: The user mesh file (``episode.mesh``), or None on the generated section, where the
            strip is named by its axial borders.
    """
    if mesh is None:
        strip = f"at axial {tile.lo_mm[0]:.0f} to {tile.hi_mm[0]:.0f} mm"
    else:
        strip = f"over {span_words(np.asarray(vertices_mm)[tile.members], mesh)}"
    where = f"region {r.name!r}, zone strip {strip}"
    if tile.ratio > SHAPE_RATIO:
        raise ConfigError(
            f"{where} cannot be ground into band: its excess over the band's middle varies {tile.ratio:.1f}:1, "
            f"more than the {SHAPE_RATIO:g}:1 the feed range {FEED_RANGE_MM_S[0]:g}-{FEED_RANGE_MM_S[1]:g} mm/s "
            "can shape in one pass, and the strip cannot be cut narrower (episode.zone_min_size_mm)"
        )
    if not np.any(gauge_mask[tile.members]):
        raise ConfigError(
            f"{where} holds no gauge point; use a finer episode.gauge_grid_mm or a larger episode.zone_min_size_mm"
        )


__all__ = ["SHAPE_RATIO", "check_region", "check_zone"]
