"""Coating and sandpaper catalogues, loaded from TOML and validated field by field (models.schema)."""

from __future__ import annotations

import operator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from models.errors import CatalogueError, unknown_name
from models.process import GRIT_RANGE
from models.schema import Count, Name, Real, check_tables, read_toml, schema, validate

CATALOGUE_DIR = Path(__file__).resolve().parent.parent / "assets" / "catalogues"
"""Shipped catalogue files: ``coatings.toml`` and ``sandpapers.toml``."""


@schema("coating")
class Coating:
    """Removal properties of one coating (see assets/catalogues/coatings.toml for sources)."""

    name: Name
    """Catalogue name, e.g. ``TR-52`` (the table's name in the file)."""
    preston_k: Real[1e-6, 1e-2]
    """Preston coefficient at P320 on fresh paper [mm per mm slid at 1 MPa]."""
    exponent_shift: Real[-0.3, 0.3]
    """Added to the sandpaper's pressure exponent [-]."""
    loading_max: Real[0.0, 0.7]
    """Largest fraction of cutting rate lost to clogging [-]."""
    loading_volume_mm3: Real[10.0, 1e6]
    """Removed volume giving 63 % of ``loading_max`` [mm^3]."""
    abrasiveness: Real[0.1, 10.0]
    """Grain wear per abrasion work, relative to TR-48 [-]."""
    density_g_cm3: Real[0.2, 5.0]
    """Density of the coating [g/cm^3]."""


@schema("sandpaper")
class Sandpaper:
    """Properties of one FEPA P grit (see assets/catalogues/sandpapers.toml for sources)."""

    grit: Count[GRIT_RANGE[0], GRIT_RANGE[1]]
    """FEPA P grit number (the table's name in the file)."""
    grit_factor: Real[0.05, 5.0]
    """Removal multiplier relative to P320 [-]."""
    pressure_exponent: Real[0.4, 1.2]
    """Pressure exponent a of the removal law [-]."""
    break_in_loss: Real[0.0, 0.6]
    """Fraction of initial cutting lost during break-in [-]."""
    break_in_time_s: Real[1.0, 600.0]
    """Break-in time constant [s]."""
    wear_work_kj: Real[1.0, 1e4]
    """Abrasion work for 63 % loss of the broken-in cutting [kJ]."""
    loading_scale: Real[0.1, 10.0]
    """Multiplier on the coating's loading volume [-]."""
    mean_particle_um: Real[1.0, 500.0]
    """FEPA median particle size [um]."""


@schema("", {"coating": "coating"})
class CoatingFile:
    """A coating catalogue file: one ``[coating.NAME]`` table per coating."""

    coating: dict[Name, Coating]
    """Coatings by name."""


@schema("", {"sandpaper": "sandpaper"})
class SandpaperFile:
    """A sandpaper catalogue file: one ``[sandpaper.GRIT]`` table per grit."""

    sandpaper: dict[Name, Sandpaper]
    """Sandpapers by their grit's table name."""


def _named(data: dict, table: str, key: str, convert, source: str) -> dict:
    """The document with each entry's table name put into it as ``key`` (converted)."""
    check_tables(data, {table: f"[{table}.NAME]"}, source, CatalogueError)
    entries = data.get(table)
    if not entries:
        raise CatalogueError(f"{source}: {table} catalogue needs at least one [{table}.NAME] table")
    out = {}
    for name, raw in entries.items():
        if not isinstance(raw, dict):
            allowed = f"a [{table}.{name}] table"
            raise CatalogueError(f"{source}: {table}.{name} = {raw!r} is not a table; allowed: {allowed}")
        if key in raw:
            raise CatalogueError(f"{source}: {table}.{name}.{key}: unknown key; the {key} is the table's name")
        out[name] = {**raw, key: convert(name)}
    return {table: out}


def _grit(name: str) -> Any:
    return int(name) if name.strip().isdigit() else name


def parse_coatings(data: dict, source: str = "coating catalogue") -> dict[str, Coating]:
    """Validate a parsed ``[coating.NAME]`` mapping into Coating records.

    Args:
        data: The TOML document as a dict; its ``coating`` table is read.
        source: Where it came from, for messages.

    Returns:
        Coatings by name.
    """
    return dict(validate(CoatingFile, _named(data, "coating", "name", str, source), source, CatalogueError).coating)


def parse_sandpapers(data: dict, source: str = "sandpaper catalogue") -> dict[int, Sandpaper]:
    """Validate a parsed ``[sandpaper.GRIT]`` mapping into Sandpaper records.

    Args:
        data: The TOML document as a dict; its ``sandpaper`` table is read.
        source: Where it came from, for messages.

    Returns:
        Sandpapers by FEPA P grit number.
    """
    papers = validate(SandpaperFile, _named(data, "sandpaper", "grit", _grit, source), source, CatalogueError)
    out: dict[int, Sandpaper] = {}
    for name, paper in papers.sandpaper.items():
        if paper.grit in out:
            raise CatalogueError(f"{source}: sandpaper.{name}: grit {paper.grit} is given twice")
        out[paper.grit] = paper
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
        coatings = read_toml(cp, "coating catalogue", CatalogueError)
        papers = read_toml(sp, "sandpaper catalogue", CatalogueError)
        return cls(
            parse_coatings(coatings, f"coating catalogue file {str(cp)!r}"),
            parse_sandpapers(papers, f"sandpaper catalogue file {str(sp)!r}"),
        )

    def coating(self, name: str) -> Coating:
        """Return the coating called ``name`` or raise CatalogueError listing the known ones."""
        try:
            return self.coatings[name]
        except KeyError:
            raise unknown_name("coating", name, self.coatings) from None

    def sandpaper(self, grit: int) -> Sandpaper:
        """Return the sandpaper of FEPA P grit ``grit`` (a whole number) or raise listing the known grits."""
        try:
            return self.sandpapers[operator.index(grit)]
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
