"""The dry-run CLI's arguments, checked strictly before any work starts (types, ranges, files, output folder)."""

from __future__ import annotations

import argparse
import os
import uuid
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator

from cell.hardware.validation import StrictModel, validate
from models.errors import ConfigError
from models.process import FEED_RANGE_MM_S, FORCE_RANGE_N, SPINDLE_RANGE_RPM

SOURCE = "dry-run arguments"
"""How messages about an argument name where it came from."""


def _num(lo: float, hi: float, *, alias: str, default=None, int_: bool = False):
    kind = int if int_ else float
    bounds = {"ge": lo, "le": hi} if int_ else {"ge": lo, "le": hi, "allow_inf_nan": False}
    return Annotated[kind | None if default is None else kind, Field(alias=alias, default=default, **bounds)]


class Endpoint(StrictModel):
    """A device address."""

    host: Annotated[str, Field(min_length=1)]
    port: Annotated[int, Field(ge=1, le=65535)]


class DryRunArgs(StrictModel):
    """Every argument of ``grindcell dry-run`` with its type and range (names as on the command line)."""

    episode: Annotated[str | None, Field(alias="--episode", default=None)]
    zones: _num(1, 10_000, alias="--zones", default=1, int_=True)
    standoff_mm: _num(0.0, 200.0, alias="--standoff-mm")
    duration_s: _num(0.01, 86_400.0, alias="--duration-s")
    rate_hz: _num(1.0, 5000.0, alias="--rate-hz", default=500.0)
    rt_priority: _num(0, 99, alias="--rt-priority", default=0, int_=True)
    emulator_rt_priority: _num(0, 99, alias="--emulator-rt-priority", default=0, int_=True)
    out: Annotated[Path | None, Field(alias="--out", default=None)]
    trajectory: Annotated[Path | None, Field(alias="--trajectory", default=None)]
    force_n: _num(*FORCE_RANGE_N, alias="--force-n")
    spindle_rpm: _num(*SPINDLE_RANGE_RPM, alias="--spindle-rpm")
    feed_mm_s: _num(*FEED_RANGE_MM_S, alias="--feed-mm-s")
    limits: Annotated[Path | None, Field(alias="--limits", default=None)]
    registers: Annotated[Path | None, Field(alias="--registers", default=None)]
    arm: Annotated[Endpoint | None, Field(alias="--arm", default=None)]
    spindle: Annotated[Endpoint | None, Field(alias="--spindle", default=None)]
    actuator: Annotated[Endpoint | None, Field(alias="--actuator", default=None)]
    twin: Annotated[str, Field(alias="--twin", default="first-order", min_length=1)]
    modbus_transport: Annotated[Literal["inline", "thread"], Field(alias="--modbus-transport", default="inline")]
    kinematics: Annotated[Literal["stand-in", "controller"], Field(alias="--kinematics", default="controller")]
    json_out: Annotated[bool, Field(alias="--json", default=False)]

    @field_validator("trajectory", "limits", "registers")
    @classmethod
    def _is_file(cls, v: Path | None) -> Path | None:
        if v is not None and not v.is_file():
            raise ValueError(f"{str(v)!r} is not a file")
        return v

    @field_validator("episode")
    @classmethod
    def _episode_file(cls, v: str | None) -> str | None:
        if v and not Path(v).is_file():
            raise ValueError(f"{v!r} is not a file (give an episode TOML, or --episode alone for the default)")
        return v


def endpoint(text: str) -> dict:
    """argparse type of ``HOST:PORT``: split it (the range is checked with the other arguments)."""
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} must be HOST:PORT, e.g. 192.168.1.20:502")
    return {"host": host, "port": int(port)}


def check_args(ns: argparse.Namespace) -> DryRunArgs:
    """Validate the parsed arguments as a whole; raise ConfigError naming each bad one.

    Besides each argument's type and range: a saved trajectory and ``--episode`` exclude each
    other, device addresses come all three or none, and the episode-only arguments need
    ``--episode``.
    """
    values = {f"--{k.replace('_', '-')}": v for k, v in vars(ns).items() if k not in ("func", "command")}
    args = validate(DryRunArgs, values, SOURCE)
    if args.trajectory is not None and args.episode is not None:
        raise ConfigError(f"{SOURCE}: give --trajectory or --episode, not both")
    given = [e for e in (args.arm, args.spindle, args.actuator) if e is not None]
    if given and len(given) != 3:
        raise ConfigError(f"{SOURCE}: give all of --arm, --spindle and --actuator, or none (emulators)")
    if args.episode is None:
        for name in ("feed_mm_s", "standoff_mm"):
            if getattr(args, name) is not None:
                flag = DryRunArgs.model_fields[name].alias
                raise ConfigError(f"{SOURCE}: {flag} applies to --episode only")
        if args.zones != 1:
            raise ConfigError(f"{SOURCE}: --zones applies to --episode only")
    if args.episode is not None and args.kinematics != "controller":
        raise ConfigError(f"{SOURCE}: --episode needs --kinematics controller (the planner's robot model)")
    return args


def prepare_out(out: Path) -> Path:
    """Create the output folder, prove it writable and clear a killed run's temporary files.

    Raises ConfigError naming the folder before any work starts when it cannot be used.
    """
    out = Path(out)
    probe = out / f".write-test-{uuid.uuid4().hex}"
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"{SOURCE}: --out {str(out)!r} is not a folder it can write: {exc.strerror or exc}") from None
    for stale in (*out.glob(".dry_run.h5.*.tmp"), *out.glob(".report.json.*.tmp")):
        try:
            pid = int(stale.name.split(".")[-2])
        except ValueError:
            continue
        if pid != os.getpid() and not _alive(pid):
            stale.unlink(missing_ok=True)
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
