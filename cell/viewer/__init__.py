"""Browser viewer of the cell (viser): thickness heatmaps, episode replay and a live view.

Names are imported on first use, so that ``cell.viewer.colormap`` (which the PNG maps use)
can be imported without viser, an optional dependency (the ``viewer`` extra).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DEFAULT_HOST": "cell.viewer.server",
    "DEFAULT_PORT": "cell.viewer.server",
    "RASTER_KEY": "cell.viewer.overlays",
    "CellViewer": "cell.viewer.server",
    "DeviationLut": "cell.viewer.colormap",
    "LiveViewer": "cell.viewer.live",
    "ReplayViewer": "cell.viewer.replay",
    "Timeline": "cell.viewer.timeline",
    "colour_bar_html": "cell.viewer.colormap",
    "deviation_rgb": "cell.viewer.colormap",
    "raster_segments": "cell.viewer.overlays",
    "zone_stats": "cell.viewer.timeline",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import a public name on first use."""
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'cell.viewer' has no attribute {name!r}")
