"""Strict reading of the hardware files: pydantic models that refuse unknown keys, one message format.

Every model derives from ``StrictModel`` (``extra="forbid"``, strict types: a string or a bool
is never read as a number; an integer is read as a float). ``read_toml`` parses a file and
validates it; ``config_error`` turns pydantic's errors into one ``ConfigError`` whose lines
each name the file, the ``table.key``, the value that arrived and what is allowed, with the
closest valid name for an unknown table or key. ``config_error`` is the one place the wording
lives (the CLI's argument checks use it too).
"""

from __future__ import annotations

import difflib
import tomllib
import types
import typing
from pathlib import Path

import annotated_types as at
from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic.fields import FieldInfo

from models.errors import ConfigError


class StrictModel(BaseModel):
    """Base of the file and argument models: unknown keys refused, strict types, frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


_UNITS = (
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_rpm_s", "rpm/s"),
    ("_mm_s", "mm/s"),
    ("_rpm", "rpm"),
    ("_rad", "rad"),
    ("_ms", "ms"),
    ("_mm", "mm"),
    ("_hz", "Hz"),
    ("_n", "N"),
    ("_s", "s"),
    ("_m", "m"),
)
_EXPECTED = {
    "float_type": "a number",
    "int_type": "an integer",
    "string_type": "a string",
    "bool_type": "true or false",
    "list_type": "a list",
    "dict_type": "a table",
    "model_type": "a table",
    "model_attributes_type": "a table",
    "finite_number": "a finite number",
    "int_from_float": "an integer",
}


def _unit(loc: tuple) -> str:
    """The unit the innermost key with one ends in (``force.max_n`` -> ``N``,
    ``stall_limit_ms.arm`` -> ``ms``), or ''."""
    for key in reversed(loc):
        name = str(key).replace("-", "_")
        unit = next((u for suffix, u in _UNITS if name.endswith(suffix)), "")
        if unit:
            return unit
    return ""


def _unwrap(tp: object) -> object:
    """The model or container type inside Annotated / Optional / a list or dict of it."""
    while True:
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if origin is typing.Annotated:
            tp = args[0]
            continue
        inner = [a for a in args if a is not type(None)]
        if origin not in (typing.Union, types.UnionType) or len(inner) != 1:
            return tp
        tp = inner[0]


def _field_at(model: type[BaseModel], loc: tuple) -> tuple[type[BaseModel] | None, object]:
    """Walk ``loc`` from ``model``; return (the model holding the last key, its FieldInfo or None)."""
    holder: object = model
    info = None
    for i, part in enumerate(loc):
        holder = _unwrap(holder)
        if isinstance(holder, type) and issubclass(holder, BaseModel):
            fields = {f.alias or k: f for k, f in holder.model_fields.items()}
            if part not in fields:
                return holder, None
            if i == len(loc) - 1:
                return holder, fields[part]
            holder, info = fields[part].annotation, fields[part]
        elif typing.get_origin(holder) in (list, tuple):
            holder = typing.get_args(holder)[0]
        elif typing.get_origin(holder) is dict:
            holder = typing.get_args(holder)[1]
        else:
            return None, info
    return None, info


def _constraints(info: object) -> list:
    """A field's constraint objects, also those inside an ``Annotated`` within an Optional."""
    found = list(getattr(info, "metadata", ()))
    stack = [getattr(info, "annotation", None)]
    while stack:
        tp = stack.pop()
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if origin is typing.Annotated:
            for m in args[1:]:
                found.extend(m.metadata if isinstance(m, FieldInfo) else [m])
            stack.append(args[0])
        elif origin in (typing.Union, types.UnionType):
            stack.extend(args)
    return found


def _allowed(info: object) -> str:
    """The range a field's constraints allow, e.g. ``[15, 65]`` or ``> 0``."""
    lo = hi = None
    lo_open = hi_open = False
    for m in _constraints(info):
        if isinstance(m, at.Ge):
            lo = m.ge
        elif isinstance(m, at.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, at.Le):
            hi = m.le
        elif isinstance(m, at.Lt):
            hi, hi_open = m.lt, True
    if lo is not None and hi is not None:
        return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return ""


def config_error(exc: ValidationError, source: str, model: type[BaseModel]) -> ConfigError:
    """Turn a pydantic ValidationError into one ConfigError, one line per problem.

    Args:
        exc: What pydantic raised.
        source: The file (or ``arguments``) the values came from, named first on every line.
        model: The model that was validated (for the valid names and ranges of each key).

    Returns:
        The error; each line reads ``SOURCE: table.key = VALUE ...`` and says what is allowed.
    """
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        key = ".".join(str(p) for p in loc) or "(top level)"
        holder, info = _field_at(model, loc)
        value, kind, ctx = err.get("input"), err["type"], err.get("ctx") or {}
        unit = _unit(loc)
        u = f" {unit}" if unit else ""
        if kind == "extra_forbidden":
            known = sorted((f.alias or k) for k, f in holder.model_fields.items()) if holder else []
            close = difflib.get_close_matches(str(loc[-1]), known, n=1, cutoff=0.0)
            what = "table" if isinstance(value, dict) else "key"
            hint = f"; did you mean {close[0]!r}?" if close else ""
            lines.append(f"{source}: unknown {what} {key}{hint} known: {', '.join(known)}")
        elif kind == "missing":
            lines.append(f"{source}: {key} is missing")
        elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            lines.append(f"{source}: {key} = {value!r}{u} is out of range; allowed {_allowed(info)}{u}")
        elif kind in ("too_short", "too_long"):
            n = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
            lines.append(f"{source}: {key} = {value!r} must be a list of {n} values")
        elif kind == "literal_error":
            lines.append(f"{source}: {key} = {value!r} must be {ctx.get('expected')}")
        elif kind in _EXPECTED:
            allowed = _allowed(info)
            tail = f" in {allowed}{u}" if allowed and kind in ("float_type", "int_type", "finite_number") else ""
            lines.append(f"{source}: {key} = {value!r} must be {_EXPECTED[kind]}{tail}")
        else:  # a model validator's own message, or another constraint
            msg = str(err["msg"]).removeprefix("Value error, ")
            lines.append(f"{source}: {key}: {msg}" if loc else f"{source}: {msg}")
    return ConfigError("\n".join(lines))


def validate(model: type[BaseModel], data: object, source: str) -> BaseModel:
    """Validate ``data`` against ``model``; raise ConfigError naming ``source`` on any problem."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise config_error(exc, source, model) from None


def read_toml(path: str | Path, what: str) -> dict:
    """Parse a TOML file; raise ConfigError naming the file if it is missing, not UTF-8 or not TOML.

    Args:
        path: The file.
        what: What it should hold, for the message (e.g. ``safety limits``).
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8"))
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder; expected a TOML file of {what}") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the {what}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}); expected a TOML file of {what}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc}); expected a TOML file of {what}") from None
