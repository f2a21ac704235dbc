"""Process physics of coating grinding, pure numpy: catalogues, footprint, removal, wear, field.

Names are imported lazily (PEP 562), so ``import models.errors`` in a device emulator does not
pay for trimesh and scipy.
"""

from __future__ import annotations

import importlib

_WHERE = {
    "BAND_MM": "process",
    "ProcessParams": "process",
    "Catalogue": "catalogue",
    "Coating": "catalogue",
    "Sandpaper": "catalogue",
    "default_catalogue": "catalogue",
    "CatalogueError": "errors",
    "CheckpointError": "errors",
    "ConfigError": "errors",
    "GrindcellError": "errors",
    "HardwareError": "errors",
    "MeshError": "errors",
    "RecordingError": "errors",
    "SafetyLimitError": "errors",
    "UnreachablePose": "errors",
    "SubstrateEvent": "field",
    "ThicknessField": "field",
    "DiscGeometry": "footprint",
    "Footprint": "footprint",
    "contact_footprint": "footprint",
    "sliding_speed": "footprint",
    "gauge_points": "gauge",
    "measure": "gauge",
    "StrokeTable": "removal",
    "preston_rate": "removal",
    "SandpaperState": "sandpaper",
    "capability": "sandpaper",
    "loading_fraction": "sandpaper",
    "wear_factor": "sandpaper",
    "VertexIndex": "surface",
    "plate_mesh": "surface",
    "vertex_areas": "surface",
    "ZonePassModel": "zone_pass",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"models.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'models' has no attribute {name!r}")
