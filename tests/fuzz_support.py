"""Helpers of the input fuzz tests: a small TOML writer, document locations, and contract checks."""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from collections.abc import Iterator

BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _string(text: str) -> str:
    """A TOML basic string: quote, backslash and control characters escaped."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(k: str) -> str:
    return k if BARE_KEY.fullmatch(k) else _string(k)  # fullmatch: "$" would let a trailing newline through


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dump_toml(doc: dict) -> str:
    """TOML text of a document of scalars, tables, tables of tables and arrays of tables."""
    lines = [f"{_key(k)} = {_value(v)}" for k, v in doc.items() if not _is_table(v) and not _is_array(v)]
    for k, v in doc.items():
        if _is_array(v):
            for row in v:
                lines += ["", f"[[{_key(k)}]]", *(f"{_key(a)} = {_value(b)}" for a, b in row.items())]
        elif _is_table(v):
            subs = {a: b for a, b in v.items() if _is_table(b)}
            lines += ["", f"[{_key(k)}]", *(f"{_key(a)} = {_value(b)}" for a, b in v.items() if a not in subs)]
            for a, b in subs.items():
                lines += ["", f"[{_key(k)}.{_key(a)}]", *(f"{_key(c)} = {_value(d)}" for c, d in b.items())]
    return "\n".join(lines) + "\n"


def _is_table(v) -> bool:
    return isinstance(v, dict)


def _is_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def leaves(doc: dict, prefix: tuple = ()) -> Iterator[tuple]:
    """Paths to every value of a document: ``("episode", "seed")``, ``("region", 1, "grit")``,
    ``("spindle", "command", 0, "address")``, ``("format_version",)``; lists of numbers are values."""
    for k, v in doc.items():
        path = (*prefix, k)
        if _is_table(v):
            yield from leaves(v, path)
        elif _is_array(v):
            for i, row in enumerate(v):
                yield from leaves(row, (*path, i))
        else:
            yield path


def get(doc, path: tuple):
    for p in path:
        doc = doc[p]
    return doc


def put(doc, path: tuple, value) -> None:
    get(doc, path[:-1])[path[-1]] = value


def bounds(ann) -> tuple[float | None, float | None]:
    """(ge, le) declared by a schema type's metadata, None where open."""
    lo = hi = None
    while typing.get_origin(ann) is typing.Annotated:
        ann, *meta = typing.get_args(ann)
        for m in meta:
            lo = getattr(m, "ge", None) if getattr(m, "ge", None) is not None else lo
            hi = getattr(m, "le", None) if getattr(m, "le", None) is not None else hi
    return lo, hi


def base_type(ann):
    while typing.get_origin(ann) is typing.Annotated:
        ann = typing.get_args(ann)[0]
    return ann


def within_contract(value, ann) -> bool:
    """Whether an accepted value honours what its schema type declares (type, finiteness, range)."""
    base = base_type(ann)
    origin = typing.get_origin(base)
    if origin is tuple:
        args = typing.get_args(base)
        items = args[:1] * len(value) if len(args) == 2 and args[1] is Ellipsis else args
        return isinstance(value, tuple) and len(items) == len(value) and all(map(within_contract, value, items))
    if origin is typing.Literal:
        return value in typing.get_args(base)
    if base is bool:
        return isinstance(value, bool)
    if base is int:
        lo, hi = bounds(ann)
        return type(value) is int and (lo is None or value >= lo) and (hi is None or value <= hi)
    if base is float:
        lo, hi = bounds(ann)
        ok = isinstance(value, float) and math.isfinite(value)
        return ok and (lo is None or value >= lo) and (hi is None or value <= hi)
    if base is str:
        least = max([getattr(m, "min_length", None) or 0 for m in _meta(ann)], default=0)
        return isinstance(value, str) and len(value) >= least and "\x00" not in value
    if _is_record(base):  # a NamedTuple or dataclass: each field within its own type
        hints = typing.get_type_hints(base, include_extras=True)
        return all(within_contract(getattr(value, k), hints[k]) for k in hints if not k.startswith("_"))
    return True


def _meta(ann) -> list:
    meta = []
    while typing.get_origin(ann) is typing.Annotated:
        ann, *more = typing.get_args(ann)
        meta += more
    return meta


def _is_record(tp) -> bool:
    return isinstance(tp, type) and (dataclasses.is_dataclass(tp) or hasattr(tp, "_fields"))


def located(obj, path: tuple):
    """The loaded value at a document path, walking fields by name and rows by index."""
    for part in path:
        obj = obj[part] if isinstance(part, int) else getattr(obj, part)
    return obj


def annotation_at(cls, path: tuple):
    """The schema type of the value at a document path below the ``@schema`` class ``cls``."""
    ann = cls
    for part in path:
        base = base_type(ann)
        if isinstance(part, int):
            args = typing.get_args(base)
            ann = args[0] if len(args) == 2 and args[1] is Ellipsis else args[part]
        else:
            ann = typing.get_type_hints(base, include_extras=True)[part]
    return ann


def keys_at(cls, path: tuple) -> set[str]:
    """The keys the table at a document path below ``cls`` may hold (empty if it holds no table)."""
    base = base_type(annotation_at(cls, path))
    return {f.name for f in dataclasses.fields(base)} if dataclasses.is_dataclass(base) else set()


def misspell(name: str, choice: int, pos: int) -> str:
    """One edit of ``name``: drop, double, swap or change a character."""
    if not name:
        return "x"
    i = pos % len(name)
    edits = (
        name[:i] + name[i + 1 :],
        name[:i] + name[i] + name[i:],
        name[:i] + name[i + 1 : i + 2] + name[i] + name[i + 2 :],
        name[:i] + ("x" if name[i] != "x" else "y") + name[i + 1 :],
    )
    return edits[choice % len(edits)] or "x"


def variants(old) -> list:
    """Bad and borderline neighbours of a shipped value: its type swapped, its sign, zero, NaN, its shape."""
    nan, inf = math.nan, math.inf
    if isinstance(old, bool):
        return [int(old), str(old).lower(), not old, [old]]
    if isinstance(old, int):
        return [float(old), old + 0.5, -old, 0, -1, str(old), True, [old], old * 10**6, old + 1]
    if isinstance(old, float):
        whole = [int(old)] if old.is_integer() else []
        return [*whole, old + 1e-9, -old, 0.0, nan, inf, -inf, str(old), [old], old * 1e6, True, old / 2]
    if isinstance(old, str):
        return [old.lower(), old + "x", "", old.upper(), 7, [old], old.replace("-", ""), old + "\x00"]
    if isinstance(old, list) and old:
        swapped = [str(x) for x in old]
        return [old[:1], [*old, old[-1]], old[::-1], swapped, old[0], [nan, *old[1:]], [*old[:-1], -inf], []]
    return [None]
