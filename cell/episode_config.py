"""Configuration of a full-cell episode: the part's coated regions and the run's settings (TOML).

Each setting is one declaration below (type, range, unit, docstring; models.schema): the
TOML keys, their checks and the messages all come from it. A file has an ``[episode]`` table
of settings and one ``[[region]]`` table per coated region; an unknown table or key is an
error that names the closest valid one. ``catalogue = "my-coatings.toml"`` under ``[episode]``
names a user catalogue file (models.catalogue.Catalogue.extended; a relative path is read
relative to the episode file) whose coatings and grits the regions may use beside the
shipped ones; every region's coating and grit are checked against that catalogue.

The part is the generated cabin section (regions by ``axial_mm`` and ``arc_mm``) unless
``mesh`` names the user's own part mesh (STL, OBJ or PLY, read relative to the episode file,
in ``mesh_units``, placed in the cell by ``mesh_position_m`` and ``mesh_rotation_deg``); its
regions are then given in the mesh's frame by ``box_mm``, ``polygon_mm`` or a PLY vertex
``label`` (cell.part, models.mesh_regions).
"""

import dataclasses
from pathlib import Path
from typing import Literal

from pydantic import field_validator, model_validator

from models.catalogue import Catalogue, load_catalogue
from models.errors import CatalogueError, ConfigError
from models.gauge import GAUGE_GRID_MM
from models.process import BAND_MM, GRIT_RANGE, TARGET_RANGE_MM, THICKNESS_RANGE_MM
from models.realism import GAUGE_SIGMA_MM, K_FACTOR_RANGE, PASS_CV
from models.schema import Count, Flag, Invalid, Name, Range, Real, Vector, check_tables, read_toml, schema, validate
from models.spray import PATCH_BLEND_MM, SprayModel
from policy.decision import check_decision

ASSETS = Path(__file__).resolve().parent.parent / "assets"
DEFAULT_EPISODE = ASSETS / "episodes" / "default.toml"
"""The shipped default episode (two regions after the paper's Table 8)."""
MIN_EXTENT_MM = 20.0
"""Smallest extent of a region along either surface coordinate [mm]."""
_SPRAY = SprayModel()
"""Defaults of the smooth spray field."""
SEED_MAX = 2**32 - 1
"""Largest seed (numpy's SeedSequence takes any non-negative int; this keeps it printable)."""


@schema("region")
class RegionSpec:
    """A coated region: on the generated section by ``axial_mm`` and ``arc_mm`` (its unroll), on a
    user mesh by one of ``box_mm``, ``polygon_mm`` or ``label`` (in the mesh's frame)."""

    name: Name
    """Identifier (unique in the episode)."""
    coating: Name
    """Coating catalogue name (checked against the episode's catalogue by ``EpisodeConfig``)."""
    target_mm: Real[TARGET_RANGE_MM[0], TARGET_RANGE_MM[1]]
    """Target residual thickness [mm]."""
    grit: Count[GRIT_RANGE[0], GRIT_RANGE[1]]
    """FEPA P grit of its sandpaper (a catalogue grit, checked like the coating)."""
    thickness_mm: Range[THICKNESS_RANGE_MM[0], THICKNESS_RANGE_MM[1]]
    """(low, high) range of the as-sprayed thickness [mm]; low at least the band above the target."""
    axial_mm: Range[-1e4, 1e4] | None = None
    """(low, high) along the section's axis [mm], at least 20 mm apart (the generated section)."""
    arc_mm: Range[-1e4, 1e4] | None = None
    """(low, high) along the arc through the apex [mm], at least 20 mm apart (the generated section)."""
    coat: Literal["spray", "patches"] = "spray"
    """As-sprayed model: ``"spray"`` (overlapping spray passes: smooth build differences,
    striping at the spray pitch, roughness; models.spray.spray_field) or ``"patches"``
    (patches of different build; models.spray.patch_field)."""
    patches: Count[1, 20] = 3
    """Number of patches of different build (``coat = "patches"``)."""
    patch_blend_mm: Real[0.0, 500.0] = PATCH_BLEND_MM
    """10-90 % width of the transitions between patches [mm] (models.spray.PATCH_BLEND_MM);
    0 gives hard steps."""
    build_length_mm: Real[5.0, 5000.0] = _SPRAY.build_length_mm
    """Correlation length of the build differences (``coat = "spray"``) [mm]."""
    spray_pitch_mm: Real[2.0, 500.0] = _SPRAY.pitch_mm
    """Spray-pass pitch, the striping's period [mm]."""
    stripe_mm: Real[0.0, 0.1] = _SPRAY.stripe_mm
    """Striping amplitude of one coat [mm]."""
    roughness_mm: Real[0.0, 0.05] = _SPRAY.roughness_mm
    """Rms roughness of the sprayed surface [mm]."""
    box_mm: tuple[Vector[3, -1e5, 1e5], Vector[3, -1e5, 1e5]] | None = None
    """On a user mesh: ``[[x0, y0, z0], [x1, y1, z1]]``, the region's vertices are those in this
    axis-aligned box of the mesh's frame [mm] (a mesh in metres is scaled to mm first)."""
    polygon_mm: tuple[Vector[2, -1e5, 1e5], ...] | None = None
    """On a user mesh: ``[[a, b], ...]``, at least 3 corners of a polygon in the mesh's frame seen
    along ``polygon_axis`` [mm]; the region's vertices are those inside it."""
    polygon_axis: Literal["x", "y", "z"] = "z"
    """Axis the polygon is seen along: ``"z"``: its corners are (x, y); ``"y"``: (x, z); ``"x"``: (y, z)."""
    label: Count[-(2**31), 2**31 - 1] | None = None
    """On a user PLY mesh: the region's vertices are those whose ``label_attribute`` equals this."""
    label_attribute: Name = "label"
    """Per-vertex PLY property that ``label`` is read from."""

    @property
    def selector(self) -> str:
        """How the region is given: ``"arc"`` (axial_mm and arc_mm), ``"box"``, ``"polygon"`` or ``"label"``."""
        for key, name in (("box_mm", "box"), ("polygon_mm", "polygon"), ("label", "label")):
            if getattr(self, key) is not None:
                return name
        return "arc"

    def spray_model(self) -> SprayModel:
        """The region's smooth spray-field settings (models.spray)."""
        return dataclasses.replace(
            _SPRAY,
            build_length_mm=self.build_length_mm,
            pitch_mm=self.spray_pitch_mm,
            stripe_mm=self.stripe_mm,
            roughness_mm=self.roughness_mm,
        )

    @model_validator(mode="after")
    def _consistent(self):
        lo, target = self.thickness_mm[0], self.target_mm
        if lo < target + BAND_MM:
            where = "above" if target >= lo else f"less than the band ({BAND_MM:g} mm) below"
            raise Invalid(
                ("target_mm",),
                target,
                f"the target is {where} the as-sprayed thickness, thickness_mm[0] = {lo!r} mm",
                f"target_mm <= thickness_mm[0] - {BAND_MM:g} mm",
            )
        given = [k for k in ("axial_mm", "arc_mm", "box_mm", "polygon_mm", "label") if getattr(self, k) is not None]
        if given not in (["axial_mm", "arc_mm"], ["box_mm"], ["polygon_mm"], ["label"]):
            allowed = "axial_mm and arc_mm (the generated section), or one of box_mm, polygon_mm, label (a user mesh)"
            raise Invalid((given[0] if given else "axial_mm",), given, "the region's extent is not given once", allowed)
        if self.box_mm is not None:
            lo, hi = self.box_mm
            for i in range(3):
                if hi[i] <= lo[i]:
                    raise Invalid(("box_mm", 1, i), hi[i], f"not above the low corner's {lo[i]!r}", "low < high")
        if self.polygon_mm is not None and len(self.polygon_mm) < 3:
            raise Invalid(("polygon_mm",), self.polygon_mm, "fewer than 3 corners", "at least 3 [a, b] corners")
        for key in ("axial_mm", "arc_mm") if self.axial_mm is not None else ():
            a, b = getattr(self, key)
            if b - a < MIN_EXTENT_MM:
                span, least = f"the region spans {b - a:g} mm", f"at least {MIN_EXTENT_MM:g} mm above {a!r}"
                raise Invalid((key, 1), b, span, least)
        return self


def _decision(value: str) -> str:
    try:
        return check_decision(value)
    except ConfigError as exc:
        raise ValueError(f"{exc}; a checkpoint comes from `grindcell train`") from None


@schema("episode", {"regions": "region"})
class EpisodeConfig:
    """Settings of one episode; the realism floor of DESIGN.md is on by default."""

    seed: Count[0, SEED_MAX] = 0
    """Seed of every random draw (thickness, hidden factors, noise)."""
    regions: tuple[RegionSpec, ...] = ()
    """The coated regions, one ``[[region]]`` table each (at least one)."""
    decision: Name = "model-based"
    """``"model-based"``, a shipped decision maker (``"maml-ppo-be"``) or a ``grindcell train`` checkpoint's path,
    either with ``+shield`` (policy.shield)."""
    max_passes: Count[1, 200] = 12
    """Pass limit per zone."""
    stop_rule: Literal["all_points", "mean"] = "all_points"
    """``"all_points"`` (a zone is done when every gauge reading is in band, or when one is
    already below the target) or ``"mean"`` (when its measured mean is in band, as in the zone
    MDP: a mean that lands high in the band leaves the zone's upper points above it)."""
    stop_guard_mm: Real[0.0, 0.02] = 0.01
    """With ``stop_rule = "all_points"``: readings within this of the band's top ask for one
    more light pass, unless the lowest is within it of the target, and a zone whose lowest
    reading is within it of the target while another reads above the band is held
    (models.stop_rule) [mm]. A guard band of twice the gauge noise, as conformance testing
    reduces a tolerance by the measurement's expanded uncertainty (ISO 14253-1): a zone whose
    readings only just fit the band leaves the points between them above it."""
    paper_usage_limit_s: Real[10.0, 3600.0] = 900.0
    """The paper is changed before a round of passes once its usage exceeds this [s]."""
    paper_conditioning_s: Real[0.0, 600.0] = 60.0
    """A new paper is broken in on a coupon this long before use [s] (a fresh paper loses
    30-40 % of its cut in its first tens of seconds)."""
    feed_mode: Literal["resolved", "uniform"] = "resolved"
    """``"resolved"``: the feed varies along every raster line so that a pass removes the
    measured excess map (models.dwell); ``"uniform"``: every line at the decision maker's feed
    (the paper's approach)."""
    zone_max_ratio: Real[1.0, 5.0] = 2.0
    """Largest ratio of highest to lowest excess (thickness above target + aim) a zone may
    hold; regions are cut into strips of whole raster lines until each holds at most this
    (models.tiles) [-]."""
    zone_min_size_mm: Real[10.0, 1000.0] = 40.0
    """Narrowest zone strip [mm]."""
    gauge_grid_mm: Real[2.0, 100.0] = GAUGE_GRID_MM
    """Spacing of the gauge points on each region [mm] (20 in the paper)."""
    gauge_edge_inset_mm: Real[0.0, 50.0] = 0.0
    """Distance of the outermost gauge points from the region's edge [mm]. 0 reads the edge rows
    themselves: rows beyond every reading are only extrapolated, and over a thick allowance
    (1.5 mm on TR-48) a removal there a few tenths of a percent off the plan adds up, pass after
    pass, to more than the band's margin without a reading to show it. A probe that cannot sit
    at a masked edge needs its foot's radius here."""
    gauge_interpolation: Literal["kriging", "rbf", "linear", "nearest"] = "kriging"
    """How the readings are interpolated over a region (models.gauge_map)."""
    gauge_sigma_mm: Real[0.0, 0.05] = GAUGE_SIGMA_MM
    """Gauge noise [mm]."""
    pass_cv: Real[0.0, 0.5] = PASS_CV
    """Pass-to-pass variation of the removal coefficient [-]."""
    k_factor_range: Range[0.2, 5.0] = K_FACTOR_RANGE
    """Range of each region's hidden true/nominal removal factor [-]."""
    signal_rate_hz: Real[1.0, 1000.0] = 50.0
    """Rate the recording keeps the control signals at [Hz]."""
    cabin_vertices: Count[1000, 5_000_000] = 50_000
    """Fewest vertices of the generated cabin surface (not used with ``mesh``)."""
    raster_margin_mm: Real[0.0, 100.0] = 16.0
    """How far the rasters extend beyond a region's edges across the lines, onto the masked
    surround, so that the region's edge gets the full coverage [mm] (on purpose: the summary
    reports what is ground there); never into another region."""
    raster_phases: Count[1, 16] = 4
    """Raster variants planned per zone, shifted by 1/n of the line spacing each; every round
    takes the one that best cancels the ripple of the rounds before (1: every pass on the same lines)."""
    wear_trim: Flag = True
    """Trim the spindle speed along each pass by the paper's predicted capability
    (cell.wear_trim), so the first lines do not cut deeper than the last."""
    cabin_apex_m: Vector[3, -2.0, 2.0] = (0.5, 0.0, 0.05)
    """World point of the top centre of the section's bounding box [m] (the robot base is the world origin)."""
    out_dir: Name = "runs/episode"
    """Folder the outputs are written to (each seed's in its ``seed<N>/`` folder)."""
    catalogue: Name | None = None
    """User catalogue file of ``[coating.NAME]`` and ``[sandpaper.GRIT]`` tables that adds to
    or overrides the shipped catalogue (assets/catalogues); None: the shipped one alone."""
    mesh: Name | None = None
    """The user's part mesh (STL, OBJ or PLY; in an episode file, relative to the file), its face
    normals on the coated side; None generates the cabin section (``cabin_vertices``)."""
    mesh_units: Literal["mm", "m"] = "mm"
    """Length unit of the mesh file's coordinates."""
    mesh_position_m: Vector[3, -2.0, 2.0] | None = None
    """World point of the mesh frame's origin [m]; None places the rotated part as the generated
    section is placed: the top centre of its bounding box at ``cabin_apex_m``."""
    mesh_rotation_deg: Vector[3, -360.0, 360.0] = (0.0, 0.0, 0.0)
    """Rotation of the mesh frame in the cell: turns about the world's x, then y, then z axis
    (extrinsic x-y-z angles) [deg]; (0, 0, 0) keeps the mesh's axes on the world's (z up)."""

    @field_validator("decision")
    @classmethod
    def _decision_exists(cls, value: str) -> str:
        return _decision(value)

    @model_validator(mode="after")
    def _regions(self):
        if not self.regions:
            raise Invalid(("regions",), [], "no coated region", "at least one [[region]] table")
        try:
            cat = load_catalogue(self.catalogue)
        except CatalogueError as exc:
            raise Invalid(("catalogue",), self.catalogue, str(exc), None) from None
        seen: set[str] = set()
        for i, r in enumerate(self.regions):
            if r.name in seen:
                raise Invalid(("regions", i, "name"), r.name, "another region has this name", "unique names")
            seen.add(r.name)
            for key in ("coating", "grit"):
                try:
                    cat.coating(r.coating) if key == "coating" else cat.sandpaper(r.grit)
                except CatalogueError as exc:
                    raise Invalid(("regions", i, key), getattr(r, key), str(exc), None) from None
            if (r.selector == "arc") != (self.mesh is None):
                what = "axial_mm and arc_mm" if self.mesh is None else "box_mm, polygon_mm or label"
                part = "the generated cabin section" if self.mesh is None else f"the user mesh {self.mesh!r}"
                key = {"arc": "axial_mm", "box": "box_mm", "polygon": "polygon_mm", "label": "label"}[r.selector]
                raise Invalid(("regions", i, key), getattr(r, key), f"a region on {part} is given by {what}", what)
        if self.mesh is not None:
            _mesh_file(self.mesh)
        return self

    def loaded_catalogue(self) -> Catalogue:
        """The catalogue this episode grinds with: the shipped one, extended by ``catalogue``."""
        return load_catalogue(self.catalogue)

    @property
    def seed_dir(self) -> Path:
        """This seed's output folder, ``<out_dir>/seed<N>/``: seeds never overwrite each other."""
        return Path(self.out_dir) / f"seed{self.seed}"

    def validate(self) -> "EpisodeConfig":
        """Return self: a config is checked when it is built (kept for callers of the old API)."""
        return self


def _mesh_file(value: str) -> None:
    """Refuse a mesh setting that names no readable STL, OBJ or PLY file (the mesh itself is
    checked when the episode is built, cell.part)."""
    suffixes = (".obj", ".ply", ".stl")
    if Path(value).suffix.lower() not in suffixes:
        raise Invalid(("mesh",), value, "not a mesh file type", f"a file ending in {', '.join(suffixes)}")
    if not Path(value).is_file():
        raise Invalid(
            ("mesh",), value, "no such file", "an existing STL, OBJ or PLY file (relative to the episode file)"
        )


def _relative_to(settings: dict, folder: Path) -> dict:
    """The settings with a relative ``mesh`` path read relative to the episode file's folder."""
    mesh = settings.get("mesh")
    if isinstance(mesh, str) and mesh and not Path(mesh).is_absolute():
        return {**settings, "mesh": str(folder / mesh)}
    return settings


TABLES = {"episode": "[episode]", "region": "[[region]]"}
"""Top-level tables of an episode file."""


def load_episode_config(path: str | Path | None = None, **overrides) -> EpisodeConfig:
    """Read an episode TOML (``[episode]`` settings and ``[[region]]`` tables) and validate it.

    Args:
        path: TOML file; the shipped default when None.
        **overrides: Setting values that replace the file's (e.g. ``seed=3``). The file's
            ``catalogue`` is read relative to the file; an overriding one as given.

    Returns:
        The validated config.

    Raises:
        ConfigError: naming the file, table, key, value and what is allowed.
    """
    p = Path(path) if path else DEFAULT_EPISODE
    source = f"episode file {str(p)!r}"
    data = read_toml(p, "episode")
    for key in data:
        if key not in TABLES and key in EpisodeConfig.__pydantic_fields__:
            raise ConfigError(f"{source}: {key}: a setting outside any table; put it under [episode]")
    check_tables(data, TABLES, source)
    if "regions" in data.get("episode", {}):
        raise ConfigError(f"{source}: episode.regions: unknown key; regions are [[region]] tables")
    settings = {**_relative_to(data.get("episode", {}), p.parent), **overrides}
    user = settings.get("catalogue")
    if isinstance(user, str) and user and "\x00" not in user:
        if "catalogue" not in overrides:
            settings["catalogue"] = user = str(p.parent / user)  # relative to the episode file
        try:  # its own message names the catalogue file (the schema's would cut a long path short)
            load_catalogue(user)
        except CatalogueError as exc:
            raise CatalogueError(f"{source}: episode.catalogue: {exc}") from None
    return validate(EpisodeConfig, {**settings, "regions": data.get("region", [])}, source)


__all__ = ["DEFAULT_EPISODE", "EpisodeConfig", "RegionSpec", "load_episode_config"]
