"""Process physics of coating grinding, pure numpy: catalogues, footprint, removal, wear, field."""

from models.catalogue import Catalogue, Coating, Sandpaper, default_catalogue
from models.errors import (
    CatalogueError,
    CheckpointError,
    ConfigError,
    GrindcellError,
    HardwareError,
    MeshError,
    RecordingError,
    SafetyLimitError,
    UnreachablePose,
)
from models.field import SubstrateEvent, ThicknessField
from models.footprint import DiscGeometry, Footprint, contact_footprint, sliding_speed
from models.gauge import gauge_points, measure
from models.process import BAND_MM, ProcessParams
from models.removal import StrokeTable, preston_rate
from models.sandpaper import SandpaperState, capability, loading_fraction, wear_factor
from models.surface import VertexIndex, plate_mesh, vertex_areas
from models.zone_pass import ZonePassModel

__all__ = [
    "BAND_MM",
    "Catalogue",
    "CatalogueError",
    "CheckpointError",
    "Coating",
    "ConfigError",
    "DiscGeometry",
    "Footprint",
    "GrindcellError",
    "HardwareError",
    "MeshError",
    "ProcessParams",
    "RecordingError",
    "SafetyLimitError",
    "Sandpaper",
    "SandpaperState",
    "StrokeTable",
    "SubstrateEvent",
    "ThicknessField",
    "UnreachablePose",
    "VertexIndex",
    "ZonePassModel",
    "capability",
    "contact_footprint",
    "default_catalogue",
    "gauge_points",
    "loading_fraction",
    "measure",
    "plate_mesh",
    "preston_rate",
    "sliding_speed",
    "vertex_areas",
    "wear_factor",
]
