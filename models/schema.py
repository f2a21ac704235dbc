"""Strict config schemas: each setting is one declaration (type, range, unit, docstring), one error format.

A schema is a frozen pydantic dataclass (``@schema``) whose fields read

    max_passes: Count[1, 200] = 12
    \"\"\"Pass limit per zone.\"\"\"

``Real[low, high]`` is a finite number (an int is taken as a float; bool, text, NaN and inf
are refused), ``Count[low, high]`` a whole number (1.5, 2.0 and true are refused),
``Range[low, high]`` a ``[low, high]`` pair in that range with low <= high,
``Vector[n, low, high]`` n numbers, ``Name`` non-empty text, ``Flag`` true or false; a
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
import tomllib
import types
import typing
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from annotated_types import Interval
from pydantic import AfterValidator, AllowInfNan, ConfigDict, Strict, StringConstraints, TypeAdapter, ValidationError
from pydantic.dataclasses import dataclass as pydantic_dataclass

from models.errors import ConfigError

STRICT = ConfigDict(extra="forbid", use_attribute_docstrings=True, validate_default=True)
"""Model config of every schema: unknown keys refused, defaults checked, docstrings kept."""


UNIT_SUFFIXES = {
    "_mm_s": "mm/s",
    "_mm3": "mm^3",
    "_g_cm3": "g/cm^3",
    "_mm": "mm",
    "_um": "um",
    "_m": "m",
    "_s": "s",
    "_hz": "Hz",
    "_n": "N",
    "_rpm": "rpm",
    "_kj": "kJ",
    "_deg": "deg",
}
"""Units of settings by the suffix of their name (``target_mm``: mm), for messages."""


def unit_of(name: str) -> str:
    """The unit a setting's name carries (``paper_usage_limit_s`` -> ``s``), or ``""``."""
    return next((u for suffix, u in UNIT_SUFFIXES.items() if name.endswith(suffix)), "")


class Invalid(ValueError):
    """A cross-field check failed; ``loc`` is the key below the validated object it concerns.

    Args:
        loc: Path below the object, e.g. ``("thickness_mm", 0)``.
        value: The value that arrived.
        problem: What is wrong with it.
        allowed: What is allowed instead.
    """

    def __init__(self, loc: tuple, value: object, problem: str, allowed: str = ""):
        super().__init__(problem)
        self.loc, self.value, self.problem, self.allowed = tuple(loc), value, problem, allowed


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
    p = Path(path)
    where = f"{kind} file {str(p)!r}"
    try:
        if p.is_dir():
            raise error(f"{where} is a folder; give a .toml file")
        if p.exists() and not p.is_file():
            raise error(f"{where} is not a regular file; give a .toml file")
        raw = p.read_bytes()
    except FileNotFoundError:
        raise error(f"{where} does not exist") from None
    except OSError as exc:
        raise error(f"{where} cannot be read: {exc.strerror or exc}") from None
    except ValueError as exc:  # e.g. a NUL in the path
        raise error(f"{where} is not a usable path: {exc}") from None
    if not raw.strip():
        raise error(f"{where} is empty")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{where} is not UTF-8 text (byte {exc.start}): a TOML file is UTF-8 text") from None
    if "\x00" in text:
        raise error(f"{where} is binary (it holds NUL bytes), not TOML text")
    try:
        return tomllib.loads(text)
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
            close = difflib.get_close_matches(name, list(tables), n=1, cutoff=0.6)
            hint = f"; did you mean {tables[close[0]]}?" if close else ""
            form = f"[{name}]" if isinstance(value, dict) else f"[[{name}]]" if isinstance(value, list) else name
            what = "key" if form == name else "table"
            raise error(f"{source}: {form}: unknown top-level {what}{hint} known: {known}")
        want_array = tables[name].startswith("[[")
        if want_array != isinstance(value, list) or (not want_array and not isinstance(value, dict)):
            raise error(f"{source}: {name} = {_show(value)} is not a table; allowed: {tables[name]} table(s)")
        if want_array and not all(isinstance(row, dict) for row in value):
            raise error(f"{source}: {name} holds a value that is not a table; allowed: {tables[name]} tables")


def format_errors(
    exc: ValidationError, cls: type, data: object = None, source: str = "", table: str | None = None
) -> str:
    """One message for a pydantic ValidationError: each problem's key, value and what is allowed.

    Args:
        exc: The error pydantic raised while building ``cls``.
        cls: The ``@schema`` class that was built.
        data: The input (a dict), to name array entries by their ``name`` key.
        source: Where the data came from, prefixed to the message.
        table: Table the keys live in (``ppo`` -> ``ppo.n_envs``); the schema's own if None.

    Returns:
        The message; one problem per line after the first when there are several.
    """
    table = getattr(cls, "__schema_table__", "") if table is None else table
    data = data if isinstance(data, Mapping) else {}
    lines = [_one(err, cls, data, table) for err in exc.errors(include_url=False)]
    head = f"{source}: " if source else ""
    if len(lines) == 1:
        return head + lines[0]
    return head + f"{len(lines)} problems:\n  " + "\n  ".join(lines)


PROBLEMS = {
    "greater_than_equal": "is out of range",
    "less_than_equal": "is out of range",
    "int_type": "is not a whole number",
    "float_type": "is not a number",
    "finite_number": "is not a finite number",
    "bool_type": "is not true or false",
    "string_type": "is not text",
    "string_too_short": "is empty",
    "string_too_long": "is too long",
    "string_pattern_mismatch": "holds a NUL character",
    "literal_error": "is not one of the choices",
    "too_short": "has too few items",
    "too_long": "has too many items",
    "tuple_type": "is not a list",
    "list_type": "is not a list",
    "dict_type": "is not a table",
    "dataclass_type": "is not a table",
    "dataclass_args_type": "is not a table",
}
"""How a message words each pydantic error type."""


def _one(err: dict, cls: type, data: Mapping, table: str) -> str:
    loc, kind = tuple(err["loc"]), err["type"]
    names = [f.name for f in dataclasses.fields(cls)] if dataclasses.is_dataclass(cls) else []
    if loc and isinstance(loc[0], int) and loc[0] < len(names):  # a positional argument
        loc = (names[loc[0]], *loc[1:])
    ctx_err = (err.get("ctx") or {}).get("error")
    if isinstance(ctx_err, Invalid):
        loc = loc + ctx_err.loc
    key = _key(loc, cls, data, table)
    ann, unit, parent = _annotation_at(cls, loc)
    if kind in ("extra_forbidden", "unexpected_keyword_argument"):
        known = [f.name for f in dataclasses.fields(parent)] if dataclasses.is_dataclass(parent) else []
        close = difflib.get_close_matches(str(loc[-1]), known, n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return f"{key}: unknown key{hint} known: {', '.join(known)}"
    allowed = describe(ann, unit)
    if kind in ("missing", "missing_argument") and loc and isinstance(loc[-1], int):  # a list too short
        ann, unit, _ = _annotation_at(cls, loc[:-1])
        value = _value_at(data, loc[:-1])
        return f"{_key(loc[:-1], cls, data, table)} = {_show(value)} has too few items; allowed: {describe(ann, unit)}"
    if kind in ("missing", "missing_argument"):
        return f"{key}: missing; allowed: {allowed}"
    if isinstance(ctx_err, Invalid):
        return f"{key} = {_show(ctx_err.value, unit)}: {ctx_err.problem}; allowed: {ctx_err.allowed or allowed}"
    value = _show(err.get("input"), unit)
    if ctx_err is not None:  # a ValueError of a field validator (e.g. an unknown catalogue name)
        return f"{key} = {value}: {ctx_err}"
    problem = PROBLEMS.get(kind, "is refused: " + err["msg"][:1].lower() + err["msg"][1:])
    return f"{key} = {value} {problem}; allowed: {allowed}"


def _show(value: object, unit: str = "") -> str:
    text = repr(list(value) if isinstance(value, tuple) else value)
    text = text if len(text) <= 80 else text[:77] + "..."
    return f"{text} {unit}" if unit and isinstance(value, int | float) and not isinstance(value, bool) else text


def _value_at(data: object, loc: tuple) -> object:
    for part in loc:
        if isinstance(part, str) and isinstance(data, Mapping):
            data = data.get(part)
        elif isinstance(part, int) and isinstance(data, Sequence) and not isinstance(data, str) and part < len(data):
            data = data[part]
        else:
            return None
    return data


def _key(loc: tuple, cls: type, data: Mapping, table: str) -> str:
    """``episode.max_passes``, ``region[1] (B).thickness_mm[0]``: the TOML name of a location."""
    if not loc:
        return table or cls.__name__
    tables = getattr(cls, "__schema_tables__", {})
    head, rest = loc[0], loc[1:]
    if head in tables:
        text = tables[head]
        if rest and isinstance(rest[0], int):
            text += f"[{rest[0]}]"
            rows = data.get(head) if isinstance(data, Mapping) else None
            row = rows[rest[0]] if isinstance(rows, Sequence) and rest[0] < len(rows) else None
            name = row.get("name") if isinstance(row, Mapping) else getattr(row, "name", None)
            if isinstance(name, str):
                text += f" ({name})"
            rest = rest[1:]
    else:
        text = f"{table}.{head}".lstrip(".")
    for part in rest:
        text += f"[{part}]" if isinstance(part, int) else f".{part}"
    return text


def split_annotation(ann) -> tuple[Any, list]:
    """(base type, metadata) of a possibly Annotated type (``Count[1, 2]`` -> ``int, [Strict, Interval]``)."""
    meta: list = []
    while typing.get_origin(ann) is Annotated:
        ann, *more = typing.get_args(ann)
        meta = more + meta
    return ann, meta


@functools.cache
def _hints(cls: type) -> dict:
    return typing.get_type_hints(cls, include_extras=True)


def _annotation_at(cls: type, loc: tuple) -> tuple[Any, str, Any]:
    """(annotation, unit, parent schema) of the value at ``loc`` below ``cls``."""
    ann, unit, parent = cls, "", cls
    for part in loc:
        base, _ = split_annotation(ann)
        if isinstance(part, str) and dataclasses.is_dataclass(base):
            hints = _hints(base)
            parent = base
            if part not in hints:
                return None, "", parent
            ann, unit = hints[part], unit_of(part)
        elif isinstance(part, str) and typing.get_origin(base) is dict:
            ann = typing.get_args(base)[1]
        elif isinstance(part, int) and typing.get_origin(base) in (tuple, list):
            args = typing.get_args(base)
            if len(args) == 2 and args[1] is Ellipsis:
                ann = args[0]
            elif part < len(args):
                ann = args[part]
            else:
                return None, unit, parent
        else:
            return None, unit, parent
    return ann, unit, parent


def _bounds(meta: list) -> str:
    lo = next((getattr(m, "ge", None) for m in meta if getattr(m, "ge", None) is not None), None)
    hi = next((getattr(m, "le", None) for m in meta if getattr(m, "le", None) is not None), None)
    if lo is None and hi is None:
        return ""
    return f" in [{_num(lo, '-inf')}, {_num(hi, 'inf')}]"


def _num(x: float | None, none: str) -> str:
    return none if x is None else str(x) if isinstance(x, int) else f"{x:g}"


def describe(ann, unit: str = "") -> str:
    """What a value of the schema type ``ann`` may be, in words (``a whole number in [1, 200]``)."""
    if ann is None:
        return "see the documentation"
    base, meta = split_annotation(ann)
    u = f" {unit}" if unit else ""
    origin = typing.get_origin(base)
    if base is bool:
        return "true or false"
    if base is int:
        return f"a whole number{_bounds(meta)}"
    if base is float:
        return f"a finite number{_bounds(meta)}{u}"
    if base is str:
        return "non-empty text (no NUL)"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(base))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(describe(a, unit) for a in typing.get_args(base) if a is not type(None))
    if origin in (tuple, list):
        args = typing.get_args(base)
        if len(args) == 2 and args[1] is Ellipsis:
            inner = args[0]
            if dataclasses.is_dataclass(split_annotation(inner)[0]):
                return "one or more tables"
            return f"a list, each {describe(inner, unit)}"
        each = describe(args[0], unit) if args else ""
        order = " with low <= high" if any(isinstance(m, AfterValidator) for m in meta) else ""
        return f"a list of {len(args)}{order}, each {each}"
    if origin is dict:
        return "tables of " + describe(typing.get_args(base)[1])
    if dataclasses.is_dataclass(base):
        return "a table with keys " + ", ".join(f.name for f in dataclasses.fields(base))
    return getattr(base, "__name__", str(base))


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
    "Vector",
    "check_config",
    "check_tables",
    "describe",
    "format_errors",
    "read_toml",
    "schema",
    "split_annotation",
    "unit_of",
    "validate",
]
