"""Coating and sandpaper catalogues, loaded from TOML and validated field by field."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from models.errors import CatalogueError, ConfigError, unknown_name
from models.errors import check_range as _check_range
from models.process import GRIT_RANGE

CATALOGUE_DIR = Path(__file__).resolve().parent.parent / "assets" / "catalogues"
"""Shipped catalogue files: ``coatings.toml`` and ``sandpapers.toml``."""


@dataclass(frozen=True)
class Coating:
    """Removal properties of one coating (see assets/catalogues/coatings.toml for sources).

    Attributes:
        name: Catalogue name, e.g. ``TR-52``.
        preston_k: Preston coefficient at P320 on fresh paper [mm per mm slid at 1 MPa].
        exponent_shift: Added to the sandpaper's pressure exponent [-].
        loading_max: Largest fraction of cutting rate lost to clogging [-].
        loading_volume_mm3: Removed volume giving 63 % of ``loading_max`` [mm^3].
        abrasiveness: Grain wear per abrasion work, relative to TR-48 [-].
        density_g_cm3: Density of the coating [g/cm^3].
    """

    name: str
    preston_k: float
    exponent_shift: float
    loading_max: float
    loading_volume_mm3: float
    abrasiveness: float
    density_g_cm3: float


@dataclass(frozen=True)
class Sandpaper:
    """Properties of one FEPA P grit (see assets/catalogues/sandpapers.toml for sources).

    Attributes:
        grit: FEPA P grit number, 180-800.
        grit_factor: Removal multiplier relative to P320 [-].
        pressure_exponent: Pressure exponent a of the removal law [-].
        break_in_loss: Fraction of initial cutting lost during break-in [-].
        break_in_time_s: Break-in time constant [s].
        wear_work_kj: Abrasion work for 63 % loss of the broken-in cutting [kJ].
        loading_scale: Multiplier on the coating's loading volume [-].
        mean_particle_um: FEPA median particle size [um].
    """

    grit: int
    grit_factor: float
    pressure_exponent: float
    break_in_loss: float
    break_in_time_s: float
    wear_work_kj: float
    loading_scale: float
    mean_particle_um: float


def check_range(field: str, value: object, low: float, high: float, unit: str = "") -> float:
    """models.errors.check_range, raising CatalogueError for catalogue fields."""
    try:
        return _check_range(field, value, low, high, unit)
    except ConfigError as exc:
        raise CatalogueError(str(exc)) from None


COATING_LIMITS: dict[str, tuple[float, float, str]] = {
    "preston_k": (1e-6, 1e-2, ""),
    "exponent_shift": (-0.3, 0.3, ""),
    "loading_max": (0.0, 0.7, ""),
    "loading_volume_mm3": (10.0, 1e6, "mm^3"),
    "abrasiveness": (0.1, 10.0, ""),
    "density_g_cm3": (0.2, 5.0, "g/cm^3"),
}
SANDPAPER_LIMITS: dict[str, tuple[float, float, str]] = {
    "grit_factor": (0.05, 5.0, ""),
    "pressure_exponent": (0.4, 1.2, ""),
    "break_in_loss": (0.0, 0.6, ""),
    "break_in_time_s": (1.0, 600.0, "s"),
    "wear_work_kj": (1.0, 1e4, "kJ"),
    "loading_scale": (0.1, 10.0, ""),
    "mean_particle_um": (1.0, 500.0, "um"),
}


def _parse_entry(kind: str, key: str, raw: Any, limits: dict[str, tuple[float, float, str]]) -> dict:
    if not isinstance(raw, dict):
        raise CatalogueError(f"{kind}.{key} must be a table of fields, got {type(raw).__name__}")
    unknown = sorted(set(raw) - set(limits))
    if unknown:
        raise CatalogueError(f"{kind}.{key}: unknown field {unknown[0]!r}; known: {', '.join(sorted(limits))}")
    missing = sorted(set(limits) - set(raw))
    if missing:
        raise CatalogueError(f"{kind}.{key}: missing field {missing[0]!r}")
    return {f: check_range(f"{kind}.{key}.{f}", raw[f], *limits[f]) for f in limits}


def _read_toml(path: Path) -> dict:
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise CatalogueError(f"catalogue file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise CatalogueError(f"catalogue file {str(path)!r} is not valid TOML: {exc}") from None


def parse_coatings(data: dict) -> dict[str, Coating]:
    """Validate a parsed ``[coating.NAME]`` mapping into Coating records.

    Args:
        data: The TOML document as a dict; its ``coating`` table is read.

    Returns:
        Coatings by name.
    """
    table = data.get("coating")
    if not isinstance(table, dict) or not table:
        raise CatalogueError("coating catalogue needs at least one [coating.NAME] table")
    out = {}
    for name, raw in table.items():
        if not name.strip():
            raise CatalogueError("coating name must not be empty")
        out[name] = Coating(name=name, **_parse_entry("coating", name, raw, COATING_LIMITS))
    return out


def parse_sandpapers(data: dict) -> dict[int, Sandpaper]:
    """Validate a parsed ``[sandpaper.GRIT]`` mapping into Sandpaper records.

    Args:
        data: The TOML document as a dict; its ``sandpaper`` table is read.

    Returns:
        Sandpapers by FEPA P grit number.
    """
    table = data.get("sandpaper")
    if not isinstance(table, dict) or not table:
        raise CatalogueError("sandpaper catalogue needs at least one [sandpaper.GRIT] table")
    out = {}
    for key, raw in table.items():
        try:
            grit = int(key)
        except ValueError:
            raise CatalogueError(
                f"sandpaper.{key}: grit must be an integer FEPA P number in [{GRIT_RANGE[0]}, {GRIT_RANGE[1]}]"
            ) from None
        check_range(f"sandpaper.{key}.grit", grit, *GRIT_RANGE)
        out[grit] = Sandpaper(grit=grit, **_parse_entry("sandpaper", key, raw, SANDPAPER_LIMITS))
    return out


@dataclass(frozen=True)
class Catalogue:
    """Coatings and sandpapers available to a cell; look entries up by name or grit."""

    coatings: dict[str, Coating]
    sandpapers: dict[int, Sandpaper]

    @classmethod
    def load(cls, coatings_path: str | Path | None = None, sandpapers_path: str | Path | None = None) -> Catalogue:
        """Load and validate catalogues; the shipped ones when a path is None.

        Args:
            coatings_path: TOML file with ``[coating.NAME]`` tables.
            sandpapers_path: TOML file with ``[sandpaper.GRIT]`` tables.

        Returns:
            The validated catalogue.
        """
        cp = Path(coatings_path) if coatings_path else CATALOGUE_DIR / "coatings.toml"
        sp = Path(sandpapers_path) if sandpapers_path else CATALOGUE_DIR / "sandpapers.toml"
        return cls(parse_coatings(_read_toml(cp)), parse_sandpapers(_read_toml(sp)))

    def coating(self, name: str) -> Coating:
        """Return the coating called ``name`` or raise CatalogueError listing the known ones."""
        try:
            return self.coatings[name]
        except KeyError:
            raise unknown_name("coating", name, self.coatings) from None

    def sandpaper(self, grit: int) -> Sandpaper:
        """Return the sandpaper of FEPA P grit ``grit`` or raise listing the known grits."""
        try:
            return self.sandpapers[int(grit)]
        except (KeyError, TypeError, ValueError):
            raise unknown_name("sandpaper grit", grit, self.sandpapers) from None

    def pressure_exponent(self, coating: str, grit: int) -> float:
        """Pressure exponent a of the removal law for this coating on this grit [-]."""
        a = self.sandpaper(grit).pressure_exponent + self.coating(coating).exponent_shift
        return float(min(max(a, 0.4), 1.2))

    def preston_k(self, coating: str, grit: int) -> float:
        """Nominal Preston coefficient of fresh paper for this pair [mm per mm slid at 1 MPa]."""
        return self.coating(coating).preston_k * self.sandpaper(grit).grit_factor


_DEFAULT: Catalogue | None = None


def default_catalogue() -> Catalogue:
    """The shipped catalogue, loaded once."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = Catalogue.load()
    return _DEFAULT


__all__ = ["CATALOGUE_DIR", "Catalogue", "Coating", "Sandpaper", "default_catalogue"]
