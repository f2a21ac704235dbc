"""Command-line arguments checked like config keys: typed from the schema types, refused before any work.

``arg(Count[1, 100_000])`` is an argparse ``type=`` that parses the text and checks it
against the schema type; a bad value is refused with the argument's name, the value and what
is allowed (``argument --zones: 0 is out of range; allowed: a whole number in [1, 100000]``).
``Parser`` turns every argparse error into a UsageError, which grindcell's main prints
(exit 2) instead of argparse exiting from deep inside.
"""

import argparse
import functools
import re
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, NamedTuple

from pydantic import TypeAdapter, ValidationError

from models.errors import UsageError
from models.schema import PROBLEMS, Count, Name, describe, split_annotation, unit_of

SEED_MAX = 2**32 - 1
"""Largest seed an argument or config takes."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors raise UsageError (with its usage line) rather than exit."""

    def error(self, message: str) -> typing.NoReturn:
        """Raise the parse error for grindcell's main to print."""
        raise UsageError(message, self.format_usage())


@functools.cache
def _adapter(ann) -> TypeAdapter:
    return TypeAdapter(ann)


def arg(ann, name: str = "") -> Callable[[str], Any]:
    """An argparse ``type=`` that parses text as the schema type ``ann`` and checks it.

    Args:
        ann: A schema type (``Count[1, 10]``, ``Real[0.0, 1.0]``, ``Name``, a ``Literal``,
            ``Vector[6, -1.0, 1.0]``: comma-separated numbers).
        name: The setting's name, for the unit in messages (``band_mm`` -> mm).

    Returns:
        The parse function; it raises argparse.ArgumentTypeError naming value and range.
    """
    base, _ = split_annotation(ann)
    unit = unit_of(name)
    allowed = describe(ann, unit)
    adapter = _adapter(ann)

    vector = typing.get_origin(base) is tuple

    def parse(text: str):
        try:
            if vector:
                value = tuple(float(v) for v in text.split(","))
            else:
                value = int(text) if base is int else float(text) if base is float else text
        except ValueError:
            kind = "a whole number" if base is int else "comma-separated numbers" if vector else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}; allowed: {allowed}") from None
        try:
            return adapter.validate_python(value)
        except ValidationError as exc:
            kind = exc.errors()[0]["type"]
            problem = "has too few items" if kind == "missing" else PROBLEMS.get(kind, "is refused")
            raise argparse.ArgumentTypeError(f"{text} {problem}; allowed: {allowed}") from None

    parse.__name__ = name or getattr(base, "__name__", "value")
    parse.annotation = ann  # what the value is checked against (tests read it)
    return parse


def choices(ann) -> tuple | None:
    """The values of a Literal schema type (for argparse ``choices=``), else None."""
    base, _ = split_annotation(ann)
    return typing.get_args(base) if typing.get_origin(base) is Literal else None


def existing_file(what: str) -> Callable[[str], str]:
    """An argparse ``type=`` taking the path of an existing regular file.

    Args:
        what: The file it must be, for messages (``"an episode TOML file"``).
    """

    def parse(text: str) -> str:
        p = Path(text)
        if not text or "\x00" in text:
            raise argparse.ArgumentTypeError(f"{text!r} is not a path; allowed: {what}")
        if p.is_dir():
            raise argparse.ArgumentTypeError(f"{text!r} is a folder; allowed: {what}")
        if not p.exists():
            raise argparse.ArgumentTypeError(f"{text!r} does not exist; allowed: {what}")
        if not p.is_file():
            raise argparse.ArgumentTypeError(f"{text!r} is not a regular file; allowed: {what}")
        return text

    parse.__name__ = "path"
    parse.annotation = Path
    return parse


seed = arg(Count[0, SEED_MAX], "seed")
"""``--seed``: a whole number in [0, 2^32 - 1]."""
port = arg(Count[1, 65535], "port")
"""``--port``: a TCP port number."""
text = arg(Name, "text")
"""A non-empty string (paths, names)."""
workers = arg(Count[1, 4096], "workers")
"""``--workers``: parallel jobs of a sweep, at least 1 (1: in process, without Ray)."""
catalogue_file = existing_file("a catalogue TOML file of [coating.NAME] and [sandpaper.GRIT] tables")
"""``--catalogue FILE``: an existing user catalogue file (models.catalogue.load_catalogue reads it)."""
SEEDS_MAX = 10_000
"""Most seeds one ``--seeds`` range takes."""
SEED_RANGE = re.compile(r"([0-9]{1,10})(?:-([0-9]{1,10}))?")


class Endpoint(NamedTuple):
    """A network address given as ``HOST:PORT``."""

    host: Name
    """Host name or address (an IPv6 address without its brackets)."""
    port: Count[1, 65535]
    """TCP or UDP port."""


def endpoint(text: str) -> Endpoint:
    """argparse ``type=`` of ``HOST:PORT`` (``192.168.1.20:502``, ``[::1]:502``): host non-empty, port 1-65535."""
    host, sep, number = text.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not sep or not host or "\x00" in host or any(c.isspace() for c in host):
        raise argparse.ArgumentTypeError(f"{text!r} is not HOST:PORT; allowed: HOST:PORT, e.g. 192.168.1.20:502")
    try:
        return Endpoint(host, port(number))
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{text} has a bad port: {exc}") from None


endpoint.annotation = Endpoint  # what the value is checked against (tests read it)


def seed_range(text: str) -> tuple[int, ...]:
    """``--seeds A-B`` (both ends included) or ``--seeds N``: the seeds, in order (argparse type)."""
    allowed = f"N or A-B with 0 <= A <= B <= {SEED_MAX} and at most {SEEDS_MAX} seeds"
    m = SEED_RANGE.fullmatch(text)
    if m is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not a seed range; allowed: {allowed}")
    low = int(m[1])
    high = int(m[2]) if m[2] is not None else low
    if high > SEED_MAX or low > high or high - low >= SEEDS_MAX:
        raise argparse.ArgumentTypeError(f"{text} is out of range; allowed: {allowed}")
    return tuple(range(low, high + 1))


seed_range.annotation = tuple[Count[0, SEED_MAX], ...]


def address(text: str) -> str:
    """``--address HOST:PORT`` of a running Ray cluster's head (argparse type); returned as given."""
    endpoint(text)
    return text


address.annotation = Name

__all__ = [
    "SEEDS_MAX",
    "SEED_MAX",
    "Endpoint",
    "Parser",
    "address",
    "arg",
    "catalogue_file",
    "choices",
    "endpoint",
    "existing_file",
    "port",
    "seed",
    "seed_range",
    "text",
    "workers",
]
