"""Configuration of a full-cell episode: the part's coated regions and the run's settings (TOML)."""

from __future__ import annotations

import tomllib
from dataclasses import MISSING, dataclass, fields, replace
from pathlib import Path

from models.catalogue import default_catalogue
from models.errors import ConfigError, check_range
from models.gauge import GAUGE_GRID_MM
from models.gauge_map import INTERPOLATIONS
from models.process import BAND_MM, TARGET_RANGE_MM, THICKNESS_RANGE_MM
from models.spray import SprayModel

ASSETS = Path(__file__).resolve().parent.parent / "assets"
DEFAULT_EPISODE = ASSETS / "episodes" / "default.toml"
"""The shipped default episode (two regions after the paper's Table 8)."""


COATS = ("spray", "patches")
"""As-sprayed thickness models of a region (models.spray)."""
FEED_MODES = ("resolved", "uniform")
"""How the feed runs along a raster line: shaped by the dwell-time schedule, or constant."""
STOP_RULES = ("all_points", "mean")
"""When a zone is finished (see EpisodeConfig.stop_rule)."""
_SPRAY = SprayModel()


@dataclass(frozen=True)
class RegionSpec:
    """A coated region on the cabin section, located in unrolled surface coordinates.

    Attributes:
        name: Identifier.
        coating: Coating catalogue name.
        target_mm: Target residual thickness [mm].
        grit: FEPA P grit of its sandpaper.
        thickness_mm: (low, high) range of the as-sprayed thickness [mm].
        axial_mm: (low, high) along the section's axis [mm].
        arc_mm: (low, high) along the arc through the apex [mm].
        coat: As-sprayed model: ``"spray"`` (overlapping spray passes: smooth build
            differences, striping at the spray pitch, roughness; models.spray.spray_field) or
            ``"patches"`` (patches of different build; models.spray.patch_field).
        patches: Number of patches (``coat = "patches"``).
        patch_blend_mm: 10-90 % width of the transitions between patches [mm]; 0 for steps.
        build_length_mm: Correlation length of the build differences (``coat = "spray"``) [mm].
        spray_pitch_mm: Spray-pass pitch, the striping's period [mm].
        stripe_mm: Striping amplitude of one coat [mm].
        roughness_mm: Rms roughness of the sprayed surface [mm].
    """

    name: str
    coating: str
    target_mm: float
    grit: int
    thickness_mm: tuple[float, float]
    axial_mm: tuple[float, float]
    arc_mm: tuple[float, float]
    coat: str = "spray"
    patches: int = 3
    patch_blend_mm: float = 30.0
    build_length_mm: float = _SPRAY.build_length_mm
    spray_pitch_mm: float = _SPRAY.pitch_mm
    stripe_mm: float = _SPRAY.stripe_mm
    roughness_mm: float = _SPRAY.roughness_mm

    def spray_model(self) -> SprayModel:
        """The region's smooth spray-field settings."""
        return replace(
            _SPRAY,
            build_length_mm=self.build_length_mm,
            pitch_mm=self.spray_pitch_mm,
            stripe_mm=self.stripe_mm,
            roughness_mm=self.roughness_mm,
        )


@dataclass(frozen=True)
class EpisodeConfig:
    """Settings of one episode; the realism floor of DESIGN.md is on by default.

    Attributes:
        seed: Seed of every random draw (thickness, hidden factors, noise).
        regions: The coated regions.
        decision: ``"model-based"`` or the path of a ``grindcell train`` checkpoint.
        max_passes: Pass limit per zone.
        stop_rule: ``"all_points"`` (a zone is done when every gauge reading is in band, or
            when one is already below the target) or ``"mean"`` (when its measured mean is in
            band, as in the zone MDP: a mean that lands high in the band leaves the zone's
            upper points above it).
        paper_usage_limit_s: The paper is changed before a round of passes once its usage
            exceeds this [s].
        paper_conditioning_s: A new paper is broken in on a coupon this long before use [s]
            (a fresh paper loses 30-40 % of its cut in its first tens of seconds).
        feed_mode: ``"resolved"``: the feed varies along every raster line so that a pass
            removes the measured excess map (models.dwell); ``"uniform"``: every line at the
            decision maker's feed (the paper's approach).
        zone_max_ratio: Largest ratio of highest to lowest excess (thickness above target + aim)
            a zone may hold; regions are cut into strips of raster lines until each holds at
            most this (models.tiles) [-].
        zone_min_size_mm: Narrowest zone strip [mm].
        gauge_grid_mm: Spacing of the gauge points on each region [mm] (20 in the paper).
        gauge_interpolation: How the readings are interpolated over a region
            (models.gauge_map.INTERPOLATIONS).
        gauge_sigma_mm: Gauge noise [mm].
        pass_cv: Pass-to-pass variation of the removal coefficient [-].
        k_factor_range: Range of each region's hidden true/nominal removal factor.
        signal_rate_hz: Rate the recording keeps the control signals at [Hz].
        cabin_vertices: Fewest vertices of the generated cabin surface.
        raster_margin_mm: How far the rasters extend beyond a region's edges across the lines,
            onto the masked surround, so that the region's edge gets the full coverage [mm]
            (on purpose: the summary reports what is ground there); never into another region.
        raster_phases: Raster variants planned per zone, shifted by 1/n of the line spacing
            each; every round takes the one that best cancels the ripple of the rounds before
            (1: every pass on the same lines).
        wear_trim: Trim the spindle speed along each pass by the paper's predicted capability
            (cell.wear_trim), so the first lines do not cut deeper than the last.
        cabin_apex_m: World point of the top centre of the section's bounding box [m]
            (the robot base is the world origin).
        out_dir: Folder the outputs are written to.
    """

    seed: int = 0
    regions: tuple[RegionSpec, ...] = ()
    decision: str = "model-based"
    max_passes: int = 12
    stop_rule: str = "all_points"
    paper_usage_limit_s: float = 900.0
    paper_conditioning_s: float = 60.0
    feed_mode: str = "resolved"
    zone_max_ratio: float = 2.0
    zone_min_size_mm: float = 40.0
    gauge_grid_mm: float = GAUGE_GRID_MM
    gauge_interpolation: str = "rbf"
    gauge_sigma_mm: float = 0.005
    pass_cv: float = 0.08
    k_factor_range: tuple[float, float] = (0.7, 1.3)
    signal_rate_hz: float = 50.0
    cabin_vertices: int = 50_000
    raster_margin_mm: float = 16.0
    raster_phases: int = 2
    wear_trim: bool = True
    cabin_apex_m: tuple[float, float, float] = (0.5, 0.0, 0.05)
    out_dir: str = "runs/episode"

    def validate(self) -> EpisodeConfig:
        """Check every field; raise ConfigError naming field, value and range."""
        if not self.regions:
            raise ConfigError("episode.regions: at least one [[region]] is needed")
        cat = default_catalogue()
        for r in self.regions:
            f = f"region.{r.name}"
            cat.coating(r.coating)
            cat.sandpaper(r.grit)
            check_range(f"{f}.target_mm", r.target_mm, *TARGET_RANGE_MM, "mm")
            check_range(f"{f}.thickness_mm[0]", r.thickness_mm[0], r.target_mm + BAND_MM, THICKNESS_RANGE_MM[1], "mm")
            check_range(f"{f}.thickness_mm[1]", r.thickness_mm[1], r.thickness_mm[0], THICKNESS_RANGE_MM[1], "mm")
            if r.coat not in COATS:
                raise ConfigError(f"{f}.coat = {r.coat!r}; allowed: {', '.join(COATS)}")
            check_range(f"{f}.patches", r.patches, 1, 20)
            check_range(f"{f}.patch_blend_mm", r.patch_blend_mm, 0.0, 500.0, "mm")
            r.spray_model()
            for name in ("axial_mm", "arc_mm"):
                lo, hi = getattr(r, name)
                check_range(f"{f}.{name}[1]", hi, lo + 20.0, 1e4, "mm")
        check_range("episode.max_passes", self.max_passes, 1, 200)
        if self.stop_rule not in STOP_RULES:
            raise ConfigError(f"episode.stop_rule = {self.stop_rule!r}; allowed: {', '.join(STOP_RULES)}")
        if self.feed_mode not in FEED_MODES:
            raise ConfigError(f"episode.feed_mode = {self.feed_mode!r}; allowed: {', '.join(FEED_MODES)}")
        check_range("episode.paper_usage_limit_s", self.paper_usage_limit_s, 10.0, 3600.0, "s")
        check_range("episode.paper_conditioning_s", self.paper_conditioning_s, 0.0, 600.0, "s")
        check_range("episode.zone_max_ratio", self.zone_max_ratio, 1.0, 5.0)
        check_range("episode.zone_min_size_mm", self.zone_min_size_mm, 10.0, 1000.0, "mm")
        check_range("episode.gauge_grid_mm", self.gauge_grid_mm, 2.0, 100.0, "mm")
        if self.gauge_interpolation not in INTERPOLATIONS:
            raise ConfigError(
                f"episode.gauge_interpolation = {self.gauge_interpolation!r}; allowed: {', '.join(INTERPOLATIONS)}"
            )
        check_range("episode.gauge_sigma_mm", self.gauge_sigma_mm, 0.0, 0.05, "mm")
        check_range("episode.pass_cv", self.pass_cv, 0.0, 0.5)
        check_range("episode.k_factor_range[0]", self.k_factor_range[0], 0.2, 5.0)
        check_range("episode.k_factor_range[1]", self.k_factor_range[1], self.k_factor_range[0], 5.0)
        check_range("episode.signal_rate_hz", self.signal_rate_hz, 1.0, 1000.0, "Hz")
        check_range("episode.cabin_vertices", self.cabin_vertices, 1000, 5e6)
        check_range("episode.raster_margin_mm", self.raster_margin_mm, 0.0, 100.0, "mm")
        check_range("episode.raster_phases", self.raster_phases, 1, 16)
        if int(self.raster_phases) != self.raster_phases:
            raise ConfigError(f"episode.raster_phases = {self.raster_phases!r} must be a whole number in [1, 16]")
        if not isinstance(self.wear_trim, bool):
            raise ConfigError(f"episode.wear_trim = {self.wear_trim!r}; allowed: true, false")
        return self


def load_episode_config(path: str | Path | None = None, **overrides) -> EpisodeConfig:
    """Read an episode TOML (``[episode]`` settings and ``[[region]]`` tables) and validate it.

    Args:
        path: TOML file; the shipped default when None.
        **overrides: Field values that replace the file's (e.g. ``seed=3``).

    Returns:
        The validated config.
    """
    p = Path(path) if path else DEFAULT_EPISODE
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"episode file {str(p)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"episode file {str(p)!r} is not valid TOML: {exc}") from None
    known = {f.name for f in fields(EpisodeConfig)} - {"regions"}
    settings = data.get("episode", {})
    bad = sorted(set(settings) - known)
    if bad:
        raise ConfigError(f"episode.{bad[0]}: unknown field; known: {', '.join(sorted(known))}")
    rknown = {f.name for f in fields(RegionSpec)}
    regions = []
    for i, row in enumerate(data.get("region", [])):
        extra = sorted(set(row) - rknown)
        if extra:
            raise ConfigError(f"region[{i}].{extra[0]}: unknown field; known: {', '.join(sorted(rknown))}")
        optional = {f.name for f in fields(RegionSpec) if f.default is not MISSING}
        missing = sorted(rknown - optional - set(row))
        if missing:
            raise ConfigError(f"region[{i}]: missing field {missing[0]!r}")
        regions.append(RegionSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in row.items()}))
    tupled = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}
    cfg = EpisodeConfig(regions=tuple(regions), **tupled)
    return replace(cfg, **overrides).validate()


__all__ = ["COATS", "DEFAULT_EPISODE", "FEED_MODES", "STOP_RULES", "EpisodeConfig", "RegionSpec", "load_episode_config"]
