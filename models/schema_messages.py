"""Messages of the config schemas: each problem's key, the value that arrived and what is allowed.

``format_errors`` turns a pydantic ValidationError into grindcell's message: the TOML name of
the key (``episode.max_passes``, ``region[1] (B).grit``), the value with its unit (the suffix
of the setting's name), what is wrong, what is allowed (from the setting's type) and, for an
unknown key, the closest valid one.
"""

import dataclasses
import difflib
import functools
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, ValidationError

UNIT_SUFFIXES = {
    "_rad_s": "rad/s",
    "_rpm_s": "rpm/s",
    "_mm_s": "mm/s",
    "_m_s": "m/s",
    "_mm3": "mm^3",
    "_g_cm3": "g/cm^3",
    "_mm": "mm",
    "_um": "um",
    "_ms": "ms",
    "_m": "m",
    "_s": "s",
    "_hz": "Hz",
    "_n": "N",
    "_rpm": "rpm",
    "_kj": "kJ",
    "_deg": "deg",
    "_rad": "rad",
}
"""Units of settings by the suffix of their name (``target_mm``: mm), for messages; a key
without one inside a table whose name has one takes the table's (``stall_limit_ms.arm``: ms)."""


def unit_of(name: str) -> str:
    """The unit a setting's name carries (``paper_usage_limit_s`` -> ``s``), or ``""``."""
    return next((u for suffix, u in UNIT_SUFFIXES.items() if name.endswith(suffix)), "")


class Invalid(ValueError):
    """A cross-field check failed; ``loc`` is the key below the validated object it concerns.

    Args:
        loc: Path below the object, e.g. ``("thickness_mm", 0)``.
        value: The value that arrived.
        problem: What is wrong with it.
        allowed: What is allowed instead (the setting's type when empty; None when the
            problem already says it, e.g. by listing the known names).
    """

    def __init__(self, loc: tuple, value: object, problem: str, allowed: str | None = ""):
        super().__init__(problem)
        self.loc, self.value, self.problem, self.allowed = tuple(loc), value, problem, allowed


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
    lines = list(dict.fromkeys(_one(err, cls, data, table) for err in exc.errors(include_url=False)))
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
        close = difflib.get_close_matches(str(loc[-1]), known, n=1, cutoff=0.0)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        given = err.get("input")
        table = isinstance(given, Mapping) or (
            isinstance(given, list) and bool(given) and isinstance(given[0], Mapping)
        )
        return f"{key}: unknown {'table' if table else 'key'}{hint or ';'} known: {', '.join(known)}"
    allowed = describe(ann, unit)
    if kind in ("missing", "missing_argument") and loc and isinstance(loc[-1], int):  # a list too short
        ann, unit, _ = _annotation_at(cls, loc[:-1])
        value = _value_at(data, loc[:-1])
        head = f"{_key(loc[:-1], cls, data, table)} = {show_value(value)}"
        return f"{head} has too few items; allowed: {describe(ann, unit)}"
    if kind in ("missing", "missing_argument"):
        return f"{key}: missing; allowed: {allowed}"
    if isinstance(ctx_err, Invalid):
        tail = "" if ctx_err.allowed is None else f"; allowed: {ctx_err.allowed or allowed}"
        return f"{key} = {show_value(ctx_err.value, unit)}: {ctx_err.problem}{tail}"
    value = show_value(err.get("input"), unit)
    if ctx_err is not None:  # a ValueError of a field validator (e.g. an unknown catalogue name)
        return f"{key} = {value}: {ctx_err}"
    problem = PROBLEMS.get(kind, "is refused: " + err["msg"][:1].lower() + err["msg"][1:])
    return f"{key} = {value} {problem}; allowed: {allowed}"


def show_value(value: object, unit: str = "") -> str:
    """The value as a message shows it: lists for tuples, at most 80 characters, a number's unit."""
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
    """``episode.max_passes``, ``region[1] (B).thickness_mm[0]``: the TOML name of a location.

    A row of an array of tables is named by its ``name`` key where it has one
    (``spindle.command[1] (speed_setpoint).address``).
    """
    if not loc:
        return table or cls.__name__
    tables = getattr(cls, "__schema_tables__", {})
    head = loc[0]
    text = tables[head] if head in tables else f"{table}.{head}".lstrip(".")
    node = data.get(head) if isinstance(data, Mapping) else None
    for part in loc[1:]:
        node = _value_at(node, (part,))
        if isinstance(part, int):
            name = node.get("name") if isinstance(node, Mapping) else getattr(node, "name", None)
            text += f"[{part}]" + (f" ({name})" if isinstance(name, str) and name else "")
        else:
            text += f".{part}"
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
        if typing.get_origin(base) in (typing.Union, types.UnionType):  # an optional setting: X | None
            inner = [a for a in typing.get_args(base) if a is not type(None)]
            if len(inner) == 1 and not isinstance(part, str):
                base, _ = split_annotation(inner[0])
        if isinstance(part, str) and dataclasses.is_dataclass(base):
            hints = _hints(base)
            parent = base
            if part not in hints:
                return None, "", parent
            ann, unit = hints[part], unit_of(part) or unit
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
        empty = not any(getattr(m, "min_length", None) for m in meta)
        return "text (no NUL)" if empty else "non-empty text (no NUL)"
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
        order = " with low <= high" if any(isinstance(m, AfterValidator) for m in meta) else ""
        if len(set(args)) > 1:  # items of their own ranges, e.g. a point's x, y, z
            return f"a list of {len(args)}{order}: " + "; ".join(describe(a, unit) for a in args)
        each = describe(args[0], unit) if args else ""
        return f"a list of {len(args)}{order}, each {each}"
    if origin is dict:
        return "tables of " + describe(typing.get_args(base)[1])
    if dataclasses.is_dataclass(base):
        return "a table with keys " + ", ".join(f.name for f in dataclasses.fields(base))
    return getattr(base, "__name__", str(base))


__all__ = [
    "PROBLEMS",
    "UNIT_SUFFIXES",
    "Invalid",
    "describe",
    "format_errors",
    "show_value",
    "split_annotation",
    "unit_of",
]
