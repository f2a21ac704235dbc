"""Fuzzed input files and arguments: each case is accepted within the contract or refused naming its key.

Hypothesis mutates the shipped episode, task and catalogue files and the hardware limits and
register files (values of every type, NaN and inf, negative and zero, wrong shapes, misspelled
and unknown keys and tables, deleted keys, empty, binary, non-UTF-8 and cut files) and every
checked option of the subcommands in ``COMMANDS``. "Runs" means parsed and validated, never ground or trained.
A case passes when it either loads, and every value it changed honours its declared type
and range exactly (nothing coerced or clipped), or raises a GrindcellError whose message
names the key (or the file, for a file that is not TOML text); anything else is a failure.
The default suite runs 1000 random cases (100 per file, 300 of arguments) and a grid of about
3000 (every key of every shipped file with each of its bad variants); ``-m slow`` adds 8000
random cases.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import functools
import json
import math
import tomllib
import typing
from pathlib import Path

import pytest
from fuzz_support import (
    annotation_at,
    dump_toml,
    get,
    keys_at,
    leaves,
    located,
    misspell,
    put,
    variants,
    within_contract,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cell.dry_run.trajectory import load_trajectory
from cell.episode_config import ASSETS, DEFAULT_EPISODE, EpisodeConfig, RegionSpec, load_episode_config
from cell.hardware.limits import DEFAULT_LIMITS, HardwareLimits, load_limits
from cell.hardware.register_file import DEFAULT_REGISTERS, RegistersFile, load_registers
from models.args import Endpoint
from models.catalogue import CATALOGUE_DIR, Catalogue, Coating, Sandpaper
from models.errors import GrindcellError, UsageError
from policy.tasks import Task, load_tasks

FILES = {
    "episode": (DEFAULT_EPISODE, load_episode_config),
    "episode-tr52": (ASSETS / "episodes" / "tr52.toml", load_episode_config),
    "tasks": (ASSETS / "tasks" / "example.toml", load_tasks),
    "coatings": (CATALOGUE_DIR / "coatings.toml", lambda p: Catalogue.load(coatings_path=p)),
    "sandpapers": (CATALOGUE_DIR / "sandpapers.toml", lambda p: Catalogue.load(sandpapers_path=p)),
    "limits": (DEFAULT_LIMITS, load_limits),
    "registers": (DEFAULT_REGISTERS, load_registers),
}
"""Shipped files and the loader that validates one (nothing else runs)."""
ROOT_SCHEMA = {"limits": HardwareLimits, "registers": RegistersFile}
"""Files whose document is one ``@schema`` tree: every table name is fixed, values are found by path."""
TABLE_SCHEMA = {
    "episode": EpisodeConfig,
    "region": RegionSpec,
    "task": Task,
    "coating": Coating,
    "sandpaper": Sandpaper,
}
"""The schema of each table's keys, for the contract of an accepted value."""

COMMANDS = {
    "episode": [],
    "view": [],
    "calibrate": [],
    "evaluate": ["model-based"],
    "report": [],
    "train ppo": [],
    "train ppo-be": [],
    "train maml-ppo-be": [],
    "train maml-vpg": [],
    "dry-run": [],
}
"""Subcommands whose checked options are fuzzed, with the arguments each needs besides.

Every option of these subcommands that takes a value must have a checked type (models.args);
an unchecked one fails ``test_every_option_of_the_fuzzed_commands_is_checked``. A subcommand
joins the fuzzing by a row here.
"""
FILE_OPTIONS = {
    ("episode", "config"): load_episode_config,
    ("dry-run", "episode"): load_episode_config,
    ("dry-run", "limits"): load_limits,
    ("dry-run", "registers"): load_registers,
    ("dry-run", "trajectory"): load_trajectory,
}
"""Options naming a file, and the loader that reads it as the command would (before any work)."""

NASTY = [
    math.nan,
    math.inf,
    -math.inf,
    0,
    0.0,
    -1,
    -0.05,
    -1e9,
    1e308,
    2**63,
    1.5,
    600.7,
    True,
    False,
    "",
    "x",
    "model-based",
    [],
    [1.0],
    [1.0, 2.0, 3.0],
    [-math.inf, 80.0],
    {},
    {"a": 1},
]
VALUES = st.one_of(
    st.sampled_from(NASTY),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.lists(st.floats(-1e4, 1e4), max_size=4),
)
ARG_TEXTS = st.one_of(
    st.sampled_from(["0", "-5", "-0.05", "1.5", "nan", "inf", "-inf", "", "abc", "1e3", "1e400", "9" * 20]),
    st.integers(-(10**7), 10**7).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=8),
)
KINDS = ("value", "element", "rename-key", "add-key", "delete-key", "rename-table", "whole-file")
FUZZ = settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
SLOW = settings(FUZZ, max_examples=1000, derandomize=False)


def _located(obj, path: tuple):
    """The loaded value at a document path (episode, region[i], task[i], coating[NAME], sandpaper[GRIT])."""
    table, *rest = path
    if table == "episode":
        return getattr(obj, rest[-1])
    if table in ("region", "task"):
        rows = obj.regions if table == "region" else obj
        return getattr(rows[rest[0]], rest[-1])
    entries = obj.coatings if table == "coating" else obj.sandpapers
    key = rest[0] if table == "coating" else int(rest[0])
    return getattr(entries[key], rest[-1])


def _names_key(message: str, names: list[str]) -> bool:
    return any(n and n in message for n in names)


@functools.cache
def _shipped(kind_of_file: str) -> dict:
    """The shipped file's document; a schema tree's defaults are written out where the file leaves
    them (the limits file's commented-out keys), so that every key is mutated."""
    doc = tomllib.loads(FILES[kind_of_file][0].read_text())
    root = ROOT_SCHEMA.get(kind_of_file)
    try:
        defaults = json.loads(json.dumps(dataclasses.asdict(root()))) if root else {}
    except GrindcellError:  # a schema without defaults for every key
        defaults = {}
    return _merged(defaults, doc)


def _merged(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merged(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def _document(kind_of_file: str) -> dict:
    return copy.deepcopy(_shipped(kind_of_file))


def _check_file_case(kind_of_file: str, data: st.DataObject, folder) -> None:
    text = FILES[kind_of_file][0].read_text()
    doc = _document(kind_of_file)
    kind = data.draw(st.sampled_from(KINDS), label="kind")
    path = tuple(data.draw(st.sampled_from(list(leaves(doc))), label="path"))
    target = folder / f"{kind_of_file}.toml"
    names, must_fail, changed = [path[-1]], False, None
    mutated = copy.deepcopy(doc)
    if kind == "value":
        value = data.draw(st.one_of(st.sampled_from(variants(get(doc, path))), VALUES), label="value")
        put(mutated, path, value)
        changed = (path, value)
    elif kind == "element":
        old = get(doc, path)
        if not isinstance(old, list) or not old:
            return
        i = data.draw(st.integers(0, len(old) - 1), label="index")
        value = data.draw(st.one_of(st.sampled_from(variants(old[i])), VALUES), label="value")
        old = list(old)
        old[i] = value
        put(mutated, path, old)
        changed = (path, old)
    elif kind == "rename-key":
        new = misspell(path[-1], data.draw(st.integers(0, 3)), data.draw(st.integers(0, 40)))
        parent = get(mutated, path[:-1])
        if new in parent or new in _keys_of(kind_of_file, path):
            return
        parent[new] = parent.pop(path[-1])
        names, must_fail = [new], True
    elif kind == "add-key":
        new = data.draw(st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), min_size=1, max_size=10))
        parent = get(mutated, path[:-1])
        if new in parent or new in _keys_of(kind_of_file, path):
            return
        parent[new] = data.draw(VALUES)
        names, must_fail = [new, repr(new)[1:-1]], True
    elif kind == "delete-key":
        del get(mutated, path[:-1])[path[-1]]
    elif kind == "rename-table":
        root = ROOT_SCHEMA.get(kind_of_file)
        if root is not None:  # every table of a schema tree has a fixed name
            levels = [i for i in range(len(path) - 1) if isinstance(path[i], str)]
        else:
            levels = [0, 1] if len(path) == 3 and isinstance(path[1], str) else [0]
        if not levels:
            return
        level = data.draw(st.sampled_from(levels), label="level")
        old = path[level]
        new = misspell(old, data.draw(st.integers(0, 3)), data.draw(st.integers(0, 40)))
        parent = get(mutated, path[:level])
        if new in parent or (root is not None and new in keys_at(root, path[:level])):
            return
        parent[new] = parent.pop(old)
        # a renamed coating is a new coating; a top-level table, or any table of a schema tree, is a typo
        names, must_fail = [new], level == 0 or root is not None
    if kind == "whole-file":
        raw = data.draw(
            st.one_of(
                st.just(b""),
                st.binary(min_size=1, max_size=64),
                st.just(text.encode("utf-16")),
                st.integers(1, len(text) - 1).map(lambda n: text[:n].encode()),
            ),
            label="bytes",
        )
        target.write_bytes(raw)
        names = [str(target), path[-1], path[0]]
    else:
        target.write_text(dump_toml(mutated))
    _outcome(kind_of_file, target, kind, path, names, must_fail, changed)


def _outcome(kind_of_file: str, target, kind: str, path: tuple, names: list, must_fail: bool, changed) -> None:
    """Load ``target``: refused naming one of ``names``, or accepted with the changed value within contract."""
    try:
        loaded = FILES[kind_of_file][1](target)
    except GrindcellError as exc:
        message = str(exc)
        assert _names_key(message, names), (kind, path, message)
        return
    assert not must_fail, f"{kind} at {path} was accepted"
    if changed is not None:
        root = ROOT_SCHEMA.get(kind_of_file)
        got = located(loaded, changed[0]) if root else _located(loaded, changed[0])
        want = tuple(changed[1]) if isinstance(changed[1], list) else changed[1]
        assert (got == want and type(got) is type(want)) or _float_of_int(got, want), (path, want, got)
        if root is not None:
            ann = annotation_at(root, path)
        else:
            ann = typing.get_type_hints(TABLE_SCHEMA[path[0]], include_extras=True)[path[-1]]
        assert within_contract(got, ann), (path, got)


GRID_ROWS = 2
"""Rows of an array of tables the grid covers (the episode's two regions; the register blocks'
first two registers): later rows are declared by the same schema and left to the random cases."""


def _grid(kind_of_file: str):
    """Every key of a shipped file with each of its variants (and each list element's)."""
    doc = _shipped(kind_of_file)
    for path in leaves(doc):
        if any(isinstance(p, int) and p >= GRID_ROWS for p in path):
            continue
        old = get(doc, path)
        for value in variants(old):
            yield path, value
        for i, item in enumerate(old if isinstance(old, list) else []):
            for value in variants(item):
                yield path, [*old[:i], value, *old[i + 1 :]]


@pytest.mark.parametrize("kind_of_file", list(FILES))
def test_every_key_of_every_shipped_file_with_each_bad_variant(kind_of_file, folder):
    """The deterministic grid below the random fuzzing: each key, its type swapped, sign, zero, NaN, shape."""
    doc = _shipped(kind_of_file)
    target = folder / f"grid-{kind_of_file}.toml"
    cases = 0
    for path, value in _grid(kind_of_file):
        mutated = copy.deepcopy(doc)
        put(mutated, path, value)
        target.write_text(dump_toml(mutated))
        _outcome(kind_of_file, target, "value", path, [path[-1]], False, (path, value))
        cases += 1
    assert cases >= 50


def _float_of_int(got, want) -> bool:
    """An int given for a number setting is taken as that float; nothing else may change type."""
    if isinstance(want, tuple) and isinstance(got, tuple) and len(got) == len(want):
        return all(a == b and (type(a) is type(b) or _float_of_int(a, b)) for a, b in zip(got, want))
    return isinstance(got, float) and type(want) is int and got == want


def _keys_of(kind_of_file: str, path: tuple) -> set[str]:
    """Valid names beside the key at ``path`` (a key renamed or added as one of them may be accepted)."""
    root = ROOT_SCHEMA.get(kind_of_file)
    if root is not None:
        return keys_at(root, path[:-1])
    return set(typing.get_type_hints(TABLE_SCHEMA.get(path[0], EpisodeConfig))) | set(TABLE_SCHEMA)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@pytest.mark.parametrize("kind_of_file", list(FILES))
@FUZZ
@given(data=st.data())
def test_mutated_shipped_file_loads_within_contract_or_names_the_key(kind_of_file, data, folder):
    _check_file_case(kind_of_file, data, folder)


@pytest.mark.slow
@pytest.mark.parametrize("kind_of_file", list(FILES))
@SLOW
@given(data=st.data())
def test_many_mutated_shipped_files(kind_of_file, data, folder):
    _check_file_case(kind_of_file, data, folder)


# -- command-line arguments -----------------------------------------------------------------------


@functools.cache
def _parser(command: str) -> argparse.ArgumentParser:
    from cell.cli import build_parser

    return build_parser(command.split()[0])


@functools.cache
def _options(command: str) -> tuple[argparse.Action, ...]:
    """The value-taking options and positionals of ``command``'s own parser."""
    parser = _parser(command)
    for word in command.split():
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[word]
    skip = (argparse._HelpAction, argparse._SubParsersAction)
    return tuple(a for a in parser._actions if a.nargs != 0 and not isinstance(a, skip))


def _checked(action: argparse.Action) -> bool:
    return action.choices is not None or hasattr(action.type, "annotation")


def test_every_option_of_the_fuzzed_commands_is_checked():
    unchecked = [f"{c} {a.option_strings or a.dest}" for c in COMMANDS for a in _options(c) if not _checked(a)]
    assert unchecked == []


def _paths(folder) -> list[str]:
    (folder / "empty.toml").write_bytes(b"")
    (folder / "binary.toml").write_bytes(b"\x00\xff\x01binary")
    (folder / "latin1.toml").write_bytes("seed = 'caf\xe9'".encode("latin-1"))
    (folder / "valid.toml").write_text(DEFAULT_EPISODE.read_text())
    names = ("missing", "empty", "binary", "latin1", "valid")
    return [str(folder), *(str(folder / f"{k}.toml") for k in names)]


def _check_argument_case(data: st.DataObject, folder) -> None:
    command = data.draw(st.sampled_from(list(COMMANDS)), label="command")
    action = data.draw(st.sampled_from(_options(command)), label="option")
    ann = getattr(action.type, "annotation", None)
    texts = st.one_of(st.sampled_from(_paths(folder)), ARG_TEXTS) if ann is Path else ARG_TEXTS
    value = data.draw(texts, label="value")
    words = command.split()
    if action.option_strings:  # OPTION=VALUE: the value is the option's even where it starts with "-"
        name, argv = action.option_strings[0], [*words, *COMMANDS[command], f"{action.option_strings[0]}={value}"]
    else:
        name, argv = action.dest, [*words, "--", value]
    try:
        parsed = getattr(_parser(command).parse_args(argv), action.dest)
        loader = FILE_OPTIONS.get((words[0], action.dest))
        if loader is not None:
            loader(parsed)
        if action.dest == "tasks" and parsed.endswith(".toml"):
            load_tasks(parsed)
    except UsageError as exc:
        assert f"argument {name}" in str(exc), (argv, str(exc))
        return
    except GrindcellError as exc:  # a file that parsed as a path but is not a valid one of its kind
        assert value in str(exc), (argv, str(exc))
        return
    if action.choices is not None:
        assert parsed in action.choices, (argv, parsed)
    elif ann is Endpoint:  # HOST:PORT, an IPv6 host in brackets
        host, _, port = value.rpartition(":")
        host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
        assert within_contract(parsed, ann) and parsed == (host, int(port)), (argv, parsed)
    elif ann is not Path:
        assert within_contract(parsed, ann), (argv, parsed)
        expect = int(value) if type(parsed) is int else float(value) if type(parsed) is float else value
        if type(parsed) is tuple:  # --seeds A-B: every seed from A to B
            low, _, high = value.partition("-")
            expect = tuple(range(int(low), int(high or low) + 1))
        assert parsed == expect, (argv, parsed)


@settings(FUZZ, max_examples=300)
@given(data=st.data())
def test_fuzzed_argument_parses_within_contract_or_names_the_option(data, folder):
    _check_argument_case(data, folder)


@pytest.mark.slow
@SLOW
@given(data=st.data())
def test_many_fuzzed_arguments(data, folder):
    _check_argument_case(data, folder)


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "model-based", "--zones", "0"],
        ["evaluate", "model-based", "--adapt-samples", "-5"],
        ["train", "ppo", "--n-envs", "0"],
        ["train", "ppo", "--checkpoint-every", "0"],
        ["train", "ppo", "--total-steps", "0"],
        ["train", "ppo", "--pass-cost", "-0.05"],
        ["train", "ppo", "--overgrind-weight", "nan"],
        ["train", "maml-ppo-be", "--task-samples", "51"],
        ["train", "ppo", "--export", ""],
        ["evaluate", "maml-ppo-be", "--tasks", "generalisatio"],
        ["train", "ppo", "--lr-actor", "nan"],
        ["report", "--zones", "0"],
        ["calibrate", "--line-spacing", "0"],
        ["episode", "--seed", "-1"],
        ["episode", "--view", "--port", "70000"],
        ["episode", "--seeds", "5-2"],
        ["episode", "--workers", "0"],
        ["report", "--address", "head:0"],
        ["report", "--max-jobs", "0"],
        ["train", "ppo", "--seeds", "0-99999"],
        ["view", "--port", "70000"],
        ["dry-run", "--rate-hz", "0"],
        ["dry-run", "--episode", "--zones", "0"],
    ],
    ids=" ".join,
)
def test_bad_argument_exits_2_naming_it_without_a_traceback(argv, capsys):
    from cell.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    flag, value = argv[-2], argv[-1]
    named = f"error: argument {flag}: {value} " in err or f"error: argument {flag}: {value!r}" in err
    assert named and "Traceback" not in err
