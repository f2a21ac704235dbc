"""Configuration of a full-cell episode: the part's coated regions and the run's settings (TOML)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

from models.catalogue import default_catalogue
from models.errors import ConfigError, check_range
from models.process import BAND_MM, TARGET_RANGE_MM, THICKNESS_RANGE_MM

ASSETS = Path(__file__).resolve().parent.parent / "assets"
DEFAULT_EPISODE = ASSETS / "episodes" / "default.toml"
"""The shipped default episode (two regions after the paper's Table 8)."""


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
        patches: Number of coats of different build in it.
    """

    name: str
    coating: str
    target_mm: float
    grit: int
    thickness_mm: tuple[float, float]
    axial_mm: tuple[float, float]
    arc_mm: tuple[float, float]
    patches: int = 2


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
        paper_usage_limit_s: The paper is changed before a pass once its usage exceeds this [s].
        paper_conditioning_s: A new paper is broken in on a coupon this long before use [s]
            (a fresh paper loses 30-40 % of its cut in its first tens of seconds).
        zone_spread_fraction: Largest allowance spread inside a zone, as a share of the band.
        gauge_sigma_mm: Gauge noise [mm].
        pass_cv: Pass-to-pass variation of the removal coefficient [-].
        k_factor_range: Range of each region's hidden true/nominal removal factor.
        signal_rate_hz: Rate the recording keeps the control signals at [Hz].
        cabin_vertices: Fewest vertices of the generated cabin surface.
        raster_margin_mm: How far each zone's raster extends beyond it [mm] (controllers.raster).
        raster_phases: Raster variants planned per zone, shifted by 1/n of the line spacing
            each; every pass takes the one that best cancels the ripple of the passes before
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
    zone_spread_fraction: float = 0.5
    gauge_sigma_mm: float = 0.005
    pass_cv: float = 0.08
    k_factor_range: tuple[float, float] = (0.7, 1.3)
    signal_rate_hz: float = 50.0
    cabin_vertices: int = 50_000
    raster_margin_mm: float = 0.0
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
            check_range(f"{f}.patches", r.patches, 1, 20)
            for name in ("axial_mm", "arc_mm"):
                lo, hi = getattr(r, name)
                check_range(f"{f}.{name}[1]", hi, lo + 20.0, 1e4, "mm")
        check_range("episode.max_passes", self.max_passes, 1, 200)
        if self.stop_rule not in ("all_points", "mean"):
            raise ConfigError(f"episode.stop_rule = {self.stop_rule!r}; allowed: all_points, mean")
        check_range("episode.paper_usage_limit_s", self.paper_usage_limit_s, 10.0, 3600.0, "s")
        check_range("episode.paper_conditioning_s", self.paper_conditioning_s, 0.0, 600.0, "s")
        check_range("episode.zone_spread_fraction", self.zone_spread_fraction, 0.05, 2.0)
        check_range("episode.gauge_sigma_mm", self.gauge_sigma_mm, 0.0, 0.05, "mm")
        check_range("episode.pass_cv", self.pass_cv, 0.0, 0.5)
        check_range("episode.k_factor_range[0]", self.k_factor_range[0], 0.2, 5.0)
        check_range("episode.k_factor_range[1]", self.k_factor_range[1], self.k_factor_range[0], 5.0)
        check_range("episode.signal_rate_hz", self.signal_rate_hz, 1.0, 1000.0, "Hz")
        check_range("episode.cabin_vertices", self.cabin_vertices, 1000, 5e6)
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
        missing = sorted(rknown - {"patches"} - set(row))
        if missing:
            raise ConfigError(f"region[{i}]: missing field {missing[0]!r}")
        regions.append(RegionSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in row.items()}))
    tupled = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()}
    cfg = EpisodeConfig(regions=tuple(regions), **tupled)
    return replace(cfg, **overrides).validate()


__all__ = ["DEFAULT_EPISODE", "EpisodeConfig", "RegionSpec", "load_episode_config"]
