"""Browser viewer of the cell (viser): thickness heatmaps, episode replay and a live view."""

from cell.viewer.colormap import DeviationLut, colour_bar_html, deviation_rgb
from cell.viewer.live import LiveViewer
from cell.viewer.overlays import RASTER_KEY, raster_segments
from cell.viewer.replay import ReplayViewer
from cell.viewer.server import DEFAULT_HOST, DEFAULT_PORT, CellViewer
from cell.viewer.timeline import Timeline, zone_stats

__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "RASTER_KEY",
    "CellViewer",
    "DeviationLut",
    "LiveViewer",
    "ReplayViewer",
    "Timeline",
    "colour_bar_html",
    "deviation_rgb",
    "raster_segments",
    "zone_stats",
]
