"""Fault injection and the JSON control port every device emulator runs on loopback."""

from __future__ import annotations

import argparse
import asyncio
import gc
import ipaddress
import json
import os
import socket
import typing
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from models import args as cli
from models.errors import ConfigError, HardwareError
from models.schema import Count, Flag, Real, schema, validate

PORT_OR_FREE = Count[0, 65535]
"""A port to bind; 0 picks a free one."""


def check_bind_host(host: str, allow_non_loopback: bool) -> str:
    """Return ``host`` if it is a loopback address or the caller explicitly allowed others.

    Args:
        host: Address to bind.
        allow_non_loopback: The ``--allow-non-loopback`` flag.
    """
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError as exc:
        raise ConfigError(f"bind host {host!r} is not an IP address or 'localhost'") from exc
    if not loopback and not allow_non_loopback:
        raise ConfigError(
            f"refusing to bind {host!r}: emulators listen on loopback only; "
            "pass --allow-non-loopback to bind another interface"
        )
    return host


@schema("faults")
class FaultRequest:
    """What a ``faults`` request (control port, ``inject``, an emulator's arguments) may set."""

    delay_s: Real[0.0, 10.0] = 0.0
    """Extra latency before every reply [s]."""
    drop_prob: Real[0.0, 1.0] = 0.0
    """Probability of dropping a reply [-], 1 drops all."""
    fault: Flag = False
    """Raise the device's fault bit."""
    stall: Flag = False
    """Freeze the readback (the device answers but stops updating and applying)."""


FAULT_TYPES = typing.get_type_hints(FaultRequest, include_extras=True)
"""The type of each fault setting (``delay_s``: ``Real[0, 10]``), for arguments and requests."""


@dataclass
class Faults:
    """Injected faults of one emulator, as ``FaultRequest`` describes them, and its drop draws."""

    delay_s: float = 0.0
    drop_prob: float = 0.0
    fault: bool = False
    stall: bool = False
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0), repr=False)

    def update(self, msg: dict) -> None:
        """Apply a ``faults`` request (any subset of ``FaultRequest``'s keys); raises ConfigError naming a bad one."""
        given = {k: v for k, v in msg.items() if k != "op"}
        checked = validate(FaultRequest, given, "faults request")
        for key in given:
            setattr(self, key, getattr(checked, key))

    def drop(self) -> bool:
        """Draw whether the next reply is dropped."""
        return self.drop_prob > 0.0 and self.rng.random() < self.drop_prob

    def as_dict(self) -> dict:
        """Return the faults as plain JSON values."""
        d = asdict(self)
        d.pop("rng")
        return d


class WireStats:
    """What an emulator received on the wire, per set-point: count, min, max, out of rated."""

    def __init__(self, rated: dict[str, tuple[float, float]]):
        """Track the set-points named in ``rated`` (name -> (low, high) [unit])."""
        self.rated = rated
        self.data: dict[str, dict[str, float]] = {}

    def record(self, name: str, value: float) -> bool:
        """Record one received value; return True when it lies inside the rated range."""
        d = self.data.setdefault(name, {"count": 0, "min": value, "max": value, "out_of_rated": 0})
        d["count"] += 1
        d["min"] = min(d["min"], value)
        d["max"] = max(d["max"], value)
        low, high = self.rated.get(name, (-np.inf, np.inf))
        ok = low <= value <= high
        if not ok:
            d["out_of_rated"] += 1
        return ok


class _ControlProtocol(asyncio.DatagramProtocol):
    def __init__(self, faults: Faults, stats: Callable[[], dict]):
        self.faults, self.stats = faults, stats
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def datagram_received(self, data: bytes, addr) -> None:
        try:
            msg = json.loads(data)
            op = msg.get("op")
            if op == "faults":
                self.faults.update(msg)
                reply = {"ok": True, "faults": self.faults.as_dict()}
            elif op == "stats":
                reply = {"ok": True, "faults": self.faults.as_dict(), "stats": self.stats()}
            else:
                reply = {"ok": False, "error": f"unknown op {op!r}; known: faults, stats"}
        except (ValueError, AttributeError, ConfigError) as exc:
            reply = {"ok": False, "error": str(exc)}
        if self.transport is not None:
            self.transport.sendto(json.dumps(reply).encode(), addr)


async def start_control_port(faults: Faults, stats: Callable[[], dict], port: int = 0) -> int:
    """Serve the control port on 127.0.0.1 and return the bound port.

    Control port: UDP on 127.0.0.1 only, one JSON object per datagram, one JSON reply.
    Requests: ``{"op": "faults", "delay_s": 0.01, "drop_prob": 1.0, "fault": true,
    "stall": false}`` (any subset; sets and returns the faults), ``{"op": "stats"}``
    (returns the emulator's wire statistics: every set-point it received, min and max).
    From a shell: ``python -m cell.dry_run.emulators.inject CONTROL_PORT --drop-prob 1``.
    """
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(
        lambda: _ControlProtocol(faults, stats), local_addr=("127.0.0.1", port)
    )
    return transport.get_extra_info("sockname")[1]


def control_request(port: int, payload: dict, timeout_s: float = 2.0) -> dict:
    """Send one request to an emulator's control port and return its reply.

    Args:
        port: The control port on 127.0.0.1.
        payload: The request, e.g. ``{"op": "faults", "drop_prob": 1.0}``.
        timeout_s: Reply timeout [s].
    """
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        s.settimeout(timeout_s)
        s.sendto(json.dumps(payload).encode(), ("127.0.0.1", port))
        try:
            reply = json.loads(s.recv(65536))
        except TimeoutError as exc:
            raise HardwareError(f"emulator control port {port} did not answer {payload}") from exc
    if not reply.get("ok"):
        raise HardwareError(f"emulator refused {payload}: {reply.get('error')}")
    return reply


def announce_ready(info: dict) -> None:
    """Print the ``READY {json}`` line the launcher waits for, after settling the heap.

    What start-up built (imports, the model, the server) is collected once and frozen out of
    the garbage collector's later passes, so that a full pass, which would otherwise walk that
    whole heap and hold a reply back for milliseconds, stays short while serving.
    """
    gc.collect()
    gc.freeze()
    print("READY " + json.dumps(info), flush=True)


async def _exit_with_parent(serving, poll_s: float = 0.5) -> None:
    """Stop serving once the process that started this one is gone (it was re-parented)."""
    parent = os.getppid()
    while os.getppid() == parent:
        await asyncio.sleep(poll_s)
    serving.cancel()


async def _serve_until_orphaned(serve, args) -> None:
    serving = asyncio.ensure_future(serve(args))
    watch = asyncio.ensure_future(_exit_with_parent(serving))
    try:
        await serving
    except asyncio.CancelledError:
        pass
    finally:
        watch.cancel()


def emulator_parser(description: str, port_help: str) -> argparse.ArgumentParser:
    """The arguments every device emulator takes, each a checked type (models.args).

    Args:
        description: What the emulator is.
        port_help: What its ``--port`` serves.
    """
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--host", type=cli.text, default="127.0.0.1", help="bind address (loopback by default)")
    ap.add_argument("--allow-non-loopback", action="store_true", help="allow binding an address other than loopback")
    port = cli.arg(PORT_OR_FREE, "port")
    ap.add_argument("--port", type=port, default=0, help=f"{port_help}; 0 picks a free one")
    ap.add_argument("--control-port", type=port, default=0, help="fault-injection UDP port; 0 picks a free one")
    ap.add_argument("--registers", type=cli.existing_file("a register TOML file"), default=None, help="register file")
    for name, text in (("delay_s", "reply delay [s]"), ("drop_prob", "reply drop probability")):
        flag = "--" + name.replace("_", "-")
        ap.add_argument(flag, type=cli.arg(FAULT_TYPES[name], name), default=0.0, help=text)
    return ap


def run_emulator(serve, args) -> int:
    """Run an emulator's ``serve(args)`` coroutine; report a start-up failure on one line.

    The launcher starts emulators in a session of their own (a Ctrl-C in the terminal reaches
    the dry run, which stops the cell through them, not the emulators themselves), so an
    emulator ends itself when its parent is gone, e.g. after a ``kill -9`` of the dry run.

    Returns:
        The process exit code: 0 on a clean stop (Ctrl-C included), 2 on a failure.
    """
    try:
        asyncio.run(_serve_until_orphaned(serve, args))
    except KeyboardInterrupt:
        return 0
    except Exception as exc:  # report any start-up failure on one line for the launcher
        print(f"FAILED {type(exc).__name__}: {exc}", flush=True)
        return 2
    return 0
