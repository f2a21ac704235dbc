"""Process physics of coating grinding, pure numpy: catalogues, footprint, removal, wear, field.

Names are imported lazily (PEP 562), so ``import models.errors`` in a device emulator does not
pay for trimesh and scipy.
"""

from __future__ import annotations

from models.lazy import lazy_exports

_WHERE = {
    "BAND_MM": "process",
    "ProcessParams": "process",
    "Catalogue": "catalogue",
    "Coating": "catalogue",
    "Sandpaper": "catalogue",
    "default_catalogue": "catalogue",
    "load_catalogue": "catalogue",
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

__all__, __getattr__, __dir__ = lazy_exports(__name__, {name: f"models.{module}" for name, module in _WHERE.items()})
