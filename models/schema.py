"""Strict config schemas: each setting is one declaration (type, range, unit, docstring), one error format.

A schema is a frozen pydantic dataclass (``@schema``) whose fields read

    max_passes: Count[1, 200] = 12
    \"\"\"Pass limit per zone.\"\"\"

``Real[low, high]`` is a finite number (an int is taken as a float; bool, text, NaN and inf
are refused), ``Count[low, high]`` a whole number (1.5, 2.0 and true are refused),
``Range[low, high]`` a ``[low, high]`` pair in that range with low <= high,
``Vector[n, low, high]`` n numbers, ``Name`` non-empty text, ``Text`` text that may be
empty, ``Flag`` true or false; a
``Literal[...]`` is one of its values. A setting's unit is the suffix of its name
(``target_mm``, ``paper_usage_limit_s``; ``UNIT_SUFFIXES``), as everywhere in grindcell.
Unknown keys are refused. Cross-field checks raise ``Invalid`` in a
``@model_validator(mode="after")`` with the key they concern.

Constructing a schema (``Cls(...)``, ``dataclasses.replace``) raises ConfigError; loading a
file (``read_toml``, ``validate``) raises ConfigError (or the given subclass) whose message
names the file, the table and key (``region[1] (B).grit``), the value that arrived and what is
allowed, and for an unknown key or table the closest valid name. pydantic is a pure-Python
dependency, so models/ keeps free of MuJoCo and torch.
"""

import dataclasses
import difflib
import functools
import hashlib
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated

from annotated_types import Interval
from pydantic import AfterValidator, AllowInfNan, ConfigDict, Strict, StringConstraints, TypeAdapter, ValidationError
from pydantic.dataclasses import dataclass as pydantic_dataclass

from models.errors import ConfigError
from models.schema_messages import (
    PROBLEMS,
    UNIT_SUFFIXES,
    Invalid,
    describe,
    format_errors,
    show_value,
    split_annotation,
    unit_of,
)

STRICT = ConfigDict(extra="forbid", use_attribute_docstrings=True, validate_default=True)
"""Model config of every schema: unknown keys refused, defaults checked, docstrings kept."""


def _spec(spec, n: int) -> tuple:
    spec = spec if isinstance(spec, tuple) else (spec,)
    if len(spec) != n:
        raise TypeError(f"expected {n} parameters, got {spec!r}")
    return spec


class Real:
    """``Real[low, high]``: a finite number in [low, high] (ints are taken as floats)."""

    def __class_getitem__(cls, spec):
        lo, hi = _spec(spec, 2)
        return Annotated[float, Strict(), AllowInfNan(False), Interval(ge=lo, le=hi)]


class Count:
    """``Count[low, high]``: a whole number in [low, high] (no float, no bool)."""

    def __class_getitem__(cls, spec):
        lo, hi = _spec(spec, 2)
        return Annotated[int, Strict(), Interval(ge=lo, le=hi)]


def _ordered(pair: tuple[float, float]) -> tuple[float, float]:
    if pair[1] < pair[0]:
        raise Invalid((1,), pair[1], f"the high end is below the low end {pair[0]!r}", "low <= high")
    return pair


class Range:
    """``Range[low, high]``: ``[a, b]`` with low <= a <= b <= high."""

    def __class_getitem__(cls, spec):
        item = Real[spec]
        return Annotated[tuple[item, item], AfterValidator(_ordered)]


class Vector:
    """``Vector[n, low, high]``: n finite numbers, each in [low, high]."""

    def __class_getitem__(cls, spec):
        n, lo, hi = _spec(spec, 3)
        return tuple[(Real[lo, hi],) * n]


Name = Annotated[str, Strict(), StringConstraints(min_length=1, max_length=500, pattern=r"^[^\x00]*$")]
"""Non-empty text without NUL characters, as a name or path."""
Text = Annotated[str, Strict(), StringConstraints(max_length=500, pattern=r"^[^\x00]*$")]
"""Text that may be empty, without NUL characters (a description)."""
Flag = Annotated[bool, Strict()]
"""true or false (1 and "yes" are refused)."""


def schema(table: str, tables: Mapping[str, str] | None = None) -> Callable[[type], type]:
    """Make a class a frozen, strict pydantic dataclass whose construction raises ConfigError.

    Args:
        table: TOML table its keys live in, for messages (``episode`` -> ``episode.max_passes``).
        tables: Fields that are arrays of tables of their own, by TOML name
            (``{"regions": "region"}``: ``region[1] (B).grit``).

    Returns:
        The class decorator.
    """

    def wrap(cls: type) -> type:
        cls = pydantic_dataclass(cls, frozen=True, config=STRICT)
        cls.__schema_table__ = table
        cls.__schema_tables__ = dict(tables or {})
        init = cls.__init__

        @functools.wraps(init)
        def __init__(self, *args, **kwargs):
            try:
                init(self, *args, **kwargs)
            except ValidationError as exc:
                raise ConfigError(format_errors(exc, cls, kwargs)) from None

        cls.__init__ = __init__
        return cls

    return wrap


@functools.cache
def _adapter(cls: type) -> TypeAdapter:
    return TypeAdapter(cls)


def validate(cls: type, data: Mapping, source: str = "", error: type[ConfigError] = ConfigError):
    """Build ``cls`` from parsed TOML, raising ``error`` with every problem named.

    Args:
        cls: A ``@schema`` class.
        data: Its keys and values (nested tables as dicts and lists).
        source: Where the data came from, e.g. ``episode file 'a.toml'``.
        error: ConfigError subclass to raise.

    Returns:
        The validated instance.
    """
    try:
        return _adapter(cls).validate_python(dict(data))
    except ValidationError as exc:
        raise error(format_errors(exc, cls, data, source)) from None


def check_config(cfg, table: str = "", error: type[ConfigError] = ConfigError):
    """Check a plain dataclass's field values against its schema-typed annotations; return it.

    For settings kept as ordinary (mutable) dataclasses, e.g. the learners' hyperparameters:
    their fields read ``n_envs: Count[1, 100_000] = 20`` as in a schema.

    Args:
        cfg: The dataclass instance.
        table: Name its keys are given under in messages (``ppo`` -> ``ppo.n_envs``).
        error: ConfigError subclass to raise.
    """
    cls = type(cfg)
    data = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    try:
        _adapter(cls).validate_python(data)
    except ValidationError as exc:
        raise error(format_errors(exc, cls, data, table=table)) from None
    return cfg


def read_toml(path: str | Path, kind: str, error: type[ConfigError] = ConfigError) -> dict:
    """Read a TOML file, refusing what is not one: a folder, a device, empty, binary or non-UTF-8.

    Args:
        path: The file.
        kind: What it holds, for messages (``"episode"`` -> ``episode file 'a.toml'``).
        error: ConfigError subclass to raise.

    Returns:
        The parsed document.
    """
    return read_toml_digest(path, kind, error)[0]


def read_toml_digest(path: str | Path, kind: str, error: type[ConfigError] = ConfigError) -> tuple[dict, str]:
    """``read_toml``, with the SHA-256 (hex) of the very bytes parsed: what a run records of an input file.

    Args:
        path: The file.
        kind: What it holds, for messages.
        error: ConfigError subclass to raise.

    Returns:
        The parsed document and the digest of the file's bytes as read.
    """
    p = Path(path)
    where = f"{kind} file {str(p)!r}"
    try:
        problem = "is a folder" if p.is_dir() else "is not a regular file" if p.exists() and not p.is_file() else ""
        raw = b"" if problem else p.read_bytes()
    except FileNotFoundError:
        raise error(f"{where} does not exist") from None
    except OSError as exc:
        raise error(f"{where} cannot be read: {exc.strerror or exc}") from None
    except ValueError as exc:  # e.g. a NUL in the path
        raise error(f"{where} is not a usable path: {exc}") from None
    if problem:
        raise error(f"{where} {problem}; give a .toml file")
    if not raw.strip():
        raise error(f"{where} is empty")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{where} is not UTF-8 text (byte {exc.start}): a TOML file is UTF-8 text") from None
    if "\x00" in text:
        raise error(f"{where} is binary (it holds NUL bytes), not TOML text")
    try:
        return tomllib.loads(text), hashlib.sha256(raw).hexdigest()
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{where} is not valid TOML: {exc}") from None


def check_tables(data: Mapping, tables: Mapping[str, str], source: str, error: type[ConfigError] = ConfigError) -> None:
    """Refuse top-level names of a TOML document that are not its known tables.

    Args:
        data: The parsed document.
        tables: Known top-level names and their TOML form (``{"episode": "[episode]"}``;
            ``"[[region]]"`` for an array of tables).
        source: Where the data came from.
        error: ConfigError subclass to raise.
    """
    known = ", ".join(tables.values())
    for name, value in data.items():
        if name not in tables:
            close = difflib.get_close_matches(name, list(tables), n=1, cutoff=0.0)
            hint = f"; did you mean {tables[close[0]]}?" if close else ""
            form = f"[{name}]" if isinstance(value, dict) else f"[[{name}]]" if isinstance(value, list) else name
            what = "key" if form == name else "table"
            raise error(f"{source}: {form}: unknown top-level {what}{hint} known: {known}")
        want_array = tables[name].startswith("[[")
        if want_array != isinstance(value, list) or (not want_array and not isinstance(value, dict)):
            raise error(f"{source}: {name} = {show_value(value)} is not a table; allowed: {tables[name]} table(s)")
        if want_array and not all(isinstance(row, dict) for row in value):
            raise error(f"{source}: {name} holds a value that is not a table; allowed: {tables[name]} tables")


__all__ = [
    "PROBLEMS",
    "STRICT",
    "UNIT_SUFFIXES",
    "Count",
    "Flag",
    "Invalid",
    "Name",
    "Range",
    "Real",
    "Text",
    "Vector",
    "check_config",
    "check_tables",
    "describe",
    "format_errors",
    "read_toml",
    "read_toml_digest",
    "schema",
    "split_annotation",
    "unit_of",
    "validate",
]
