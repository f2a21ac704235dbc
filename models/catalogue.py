"""Coating and sandpaper catalogues, loaded from TOML and validated field by field (models.schema)."""

from __future__ import annotations

import dataclasses
import hashlib
import operator
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from models.errors import CatalogueError, unknown_name
from models.process import GRIT_RANGE
from models.schema import Count, Name, Real, check_tables, read_toml, read_toml_digest, schema, validate

CATALOGUE_DIR = Path(__file__).resolve().parent.parent / "assets" / "catalogues"
"""Shipped catalogue files: ``coatings.toml`` and ``sandpapers.toml``."""
USER_TABLES = {"coating": "[coating.NAME]", "sandpaper": "[sandpaper.GRIT]"}
"""Tables a user catalogue file may hold (either or both)."""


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


def _named(data: dict, table: str, key: str, convert, source: str, base: Mapping | None = None) -> dict:
    """The document with each entry's table name put into it as ``key`` (converted).

    ``base`` maps a converted name to the fields an entry starts from (a user file's override
    of a shipped entry gives only the keys it changes).
    """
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
        out[name] = {**(base or {}).get(convert(name), {}), **raw, key: convert(name)}
    return {table: out}


def _grit(name: str) -> Any:
    return int(name) if name.strip().isdigit() else name


def _fields(entries: Mapping, key: str) -> dict:
    """Each entry's fields without its name ``key``, by name: what a user override starts from."""
    return {name: {k: v for k, v in dataclasses.asdict(e).items() if k != key} for name, e in entries.items()}


def parse_coatings(
    data: dict, source: str = "coating catalogue", base: Mapping[str, Coating] | None = None
) -> dict[str, Coating]:
    """Validate a parsed ``[coating.NAME]`` mapping into Coating records.

    Args:
        data: The TOML document as a dict; its ``coating`` table is read.
        source: Where it came from, for messages.
        base: Coatings a table of the same name overrides key by key (its other keys kept).

    Returns:
        Coatings by name (the tables of ``data`` only).
    """
    named = _named(data, "coating", "name", str, source, _fields(base or {}, "name"))
    return dict(validate(CoatingFile, named, source, CatalogueError).coating)


def parse_sandpapers(
    data: dict, source: str = "sandpaper catalogue", base: Mapping[int, Sandpaper] | None = None
) -> dict[int, Sandpaper]:
    """Validate a parsed ``[sandpaper.GRIT]`` mapping into Sandpaper records.

    Args:
        data: The TOML document as a dict; its ``sandpaper`` table is read.
        source: Where it came from, for messages.
        base: Sandpapers a table of the same grit overrides key by key (its other keys kept).

    Returns:
        Sandpapers by FEPA P grit number (the tables of ``data`` only).
    """
    named = _named(data, "sandpaper", "grit", _grit, source, _fields(base or {}, "grit"))
    papers = validate(SandpaperFile, named, source, CatalogueError)
    out: dict[int, Sandpaper] = {}
    for name, paper in papers.sandpaper.items():
        if paper.grit in out:
            raise CatalogueError(f"{source}: sandpaper.{name}: grit {paper.grit} is given twice")
        out[paper.grit] = paper
    return out


@dataclass(frozen=True)
class Catalogue:
    """Coatings and sandpapers available to a cell; look entries up by name or grit.

    A user catalogue file (``extended``) adds coatings and grits to the shipped ones or
    overrides them by name; its path is kept in ``user_file`` so that a name neither file
    defines is reported with both, and the SHA-256 of the bytes it was read from in
    ``user_sha256``, so that a run can record which content it used (an edited file is another
    catalogue).
    """

    coatings: dict[str, Coating]
    sandpapers: dict[int, Sandpaper]
    coatings_file: str = ""
    """The coating catalogue file the entries were read from (for messages)."""
    sandpapers_file: str = ""
    """The sandpaper catalogue file the entries were read from (for messages)."""
    user_file: str = ""
    """The user catalogue file that extends them, or ``""``."""
    user_sha256: str = ""
    """SHA-256 (hex) of the user file's bytes as they were read, or ``""`` without one."""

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
            str(cp),
            str(sp),
        )

    def extended(self, path: str | Path) -> Catalogue:
        """This catalogue with a user catalogue file's coatings and sandpapers added or overriding.

        The file holds ``[coating.NAME]`` and/or ``[sandpaper.GRIT]`` tables, checked like the
        shipped ones. A table whose name (or grit) this catalogue has overrides that entry key
        by key: it gives only the keys it changes. A new name gives every key.

        Args:
            path: The user catalogue TOML file.

        Returns:
            The combined catalogue (``user_file`` set to ``path``, ``user_sha256`` to its content's digest).

        Raises:
            CatalogueError: naming the file, the table, the key, the value and what is allowed.
        """
        source = f"catalogue file {str(path)!r}"
        data, sha = read_toml_digest(path, "catalogue", CatalogueError)
        check_tables(data, USER_TABLES, source, CatalogueError)
        if not data:
            raise CatalogueError(f"{source} holds no table; allowed: {' and/or '.join(USER_TABLES.values())} tables")
        coatings, papers = dict(self.coatings), dict(self.sandpapers)
        if "coating" in data:
            coatings.update(parse_coatings({"coating": data["coating"]}, source, self.coatings))
        if "sandpaper" in data:
            papers.update(parse_sandpapers({"sandpaper": data["sandpaper"]}, source, self.sandpapers))
        return Catalogue(coatings, papers, self.coatings_file, self.sandpapers_file, str(path), sha)

    def _neither(self, base: str) -> str:
        """``; neither 'shipped' nor 'user' defines it`` when a user file extends the catalogue."""
        return f"; neither {base!r} nor {self.user_file!r} defines it" if self.user_file else ""

    def coating(self, name: str) -> Coating:
        """Return the coating called ``name`` or raise CatalogueError listing the known ones."""
        try:
            return self.coatings[name]
        except KeyError:
            err = unknown_name("coating", name, self.coatings)
            raise CatalogueError(f"{err}{self._neither(self.coatings_file)}") from None

    def sandpaper(self, grit: int) -> Sandpaper:
        """Return the sandpaper of FEPA P grit ``grit`` (a whole number) or raise listing the known grits."""
        try:
            return self.sandpapers[operator.index(grit)]
        except (KeyError, TypeError, ValueError):
            err = unknown_name("sandpaper grit", grit, self.sandpapers)
            raise CatalogueError(f"{err}{self._neither(self.sandpapers_file)}") from None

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


_USER: dict[tuple, Catalogue] = {}


def load_catalogue(user_file: str | Path | None = None) -> Catalogue:
    """The shipped catalogue, extended by a user catalogue file when one is given (``Catalogue.extended``).

    Loaded once per file content (its path and bytes), so the many readers of one episode or
    task set share it, and an edited file is read again.

    Args:
        user_file: The user catalogue TOML file; None or ``""`` for the shipped catalogue alone.

    Returns:
        The catalogue.

    Raises:
        CatalogueError: the file is missing, unreadable or holds a bad value (named).
    """
    if user_file is None or str(user_file) == "":
        return default_catalogue()
    p = Path(user_file)
    try:
        if not p.is_file():  # a folder or a device: read_toml refuses it without reading it
            return default_catalogue().extended(p)
        key = (str(p.resolve()), str(user_file), hashlib.sha256(p.read_bytes()).digest())
    except (OSError, ValueError):  # read_toml words the problem
        return default_catalogue().extended(user_file)
    if key not in _USER:
        _USER[key] = default_catalogue().extended(user_file)
    return _USER[key]


__all__ = ["CATALOGUE_DIR", "USER_TABLES", "Catalogue", "Coating", "Sandpaper", "default_catalogue", "load_catalogue"]
