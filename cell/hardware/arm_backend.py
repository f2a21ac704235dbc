"""Arm backend over the GJS1 joint stream (UDP), non-blocking on both read and write."""

from __future__ import annotations

import operator
import socket
import time
from collections.abc import Mapping

from cell.hardware import joint_stream as gjs
from cell.hardware.interface import HardwareBackend
from cell.hardware.specs import InterfaceSpec, arm_command_specs, arm_state_specs, joint_names
from models.errors import HardwareError


class JointStreamBackend(HardwareBackend):
    """The arm, streamed one command datagram per cycle; see ``joint_stream`` for GJS1.

    A state is fresh when it is newer than the last fresh one and answers one of the last
    two commands sent (a reply at most one cycle late); a delayed stream whose answers lag
    further is not fresh, however regularly it arrives. ``answered_at`` is the time the
    command a fresh state answers was sent.
    """

    name = "arm"

    def __init__(self, host: str, port: int, period_s: float = 0.002):
        """Describe the arm link.

        Args:
            host: Arm controller address.
            port: Its GJS1 UDP port.
            period_s: Nominal control period sent in every command [s].
        """
        self.host, self.port = host, port
        self.period_us = round(period_s * 1e6)
        self._sock: socket.socket | None = None
        self._seq = 0
        self._last_echo: int | None = None
        self._connected = False
        self._q_names = [f"arm/{j}/position" for j in joint_names()]
        self._qd_names = [f"arm/{j}/velocity" for j in joint_names()]
        self._q_of, self._qd_of = operator.itemgetter(*self._q_names), operator.itemgetter(*self._qd_names)
        self._sent_at: dict[int, float] = {}  # seq -> when it was sent [s], the last few
        self._answered_at = float("nan")
        self.stats = {"sent": 0, "received": 0, "stale_dropped": 0, "malformed": 0}
        self.last_rtt_s = float("nan")

    def state_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return arm_state_specs()

    def command_interfaces(self) -> tuple[InterfaceSpec, ...]:
        return arm_command_specs()

    def connect(self) -> None:
        """Open the UDP socket, bound to the interface that reaches ``host``."""
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            local = "127.0.0.1" if self.host.startswith("127.") or self.host == "localhost" else ""
            sock.bind((local, 0))
            sock.connect((self.host, self.port))
            sock.setblocking(False)
        except OSError as exc:
            raise HardwareError(f"cannot open the GJS1 link to {self.host}:{self.port}: {exc}") from exc
        self._sock = sock
        self._connected = True

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def read(self, state: dict[str, float], now_s: float) -> None:
        newest: gjs.JointState | None = None
        sock, stats = self._sock, self.stats
        while sock is not None:
            try:
                data = sock.recv(512)
            except BlockingIOError:
                break
            except ConnectionRefusedError:  # ICMP port unreachable: nobody listens
                self._connected = False
                break
            try:
                msg = gjs.unpack_state(data)
            except HardwareError:
                stats["malformed"] += 1
                continue
            stats["received"] += 1
            if gjs.seq_newer(msg.echo_seq, self._last_echo) and (
                newest is None or gjs.seq_newer(msg.echo_seq, newest.echo_seq)
            ):
                newest = msg
                if msg.echo_seq == self._seq:
                    break  # answers the latest command: nothing newer can be queued
            else:
                stats["stale_dropped"] += 1
        state["arm/fresh"] = 0.0
        if newest is not None and ((self._seq - newest.echo_seq) & 0xFFFFFFFF) > 1:
            self.stats["stale_dropped"] += 1  # answers a command older than the last two
            self._last_echo = newest.echo_seq
            newest = None
        if newest is not None:
            self._connected = True
            self._last_echo = newest.echo_seq
            state.update(zip(self._q_names, newest.q))
            state.update(zip(self._qd_names, newest.qd))
            state["arm/status"] = float(newest.status)
            state["arm/fault"] = 1.0 if newest.status & gjs.STATUS_FAULT else 0.0
            state["arm/fresh"] = 1.0
            self._answered_at = self._sent_at.get(newest.echo_seq, self._answered_at)
            self.last_rtt_s = (time.monotonic_ns() - newest.echo_t_ns) * 1e-9
        state["arm/connected"] = 1.0 if self._connected else 0.0
        state["arm/answered_at"] = self._answered_at

    def write(self, command: Mapping[str, float], now_s: float) -> None:
        if self._sock is None:
            raise HardwareError("the GJS1 link is not open; call connect() first")
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        flags = gjs.FLAG_ENABLE if command["arm/enable"] >= 0.5 else 0
        data = gjs.pack_command(
            flags, self._seq, time.monotonic_ns(), self.period_us, self._q_of(command), self._qd_of(command)
        )
        sent_at = self._sent_at
        sent_at[self._seq] = now_s
        if len(sent_at) > 8:
            del sent_at[next(iter(sent_at))]
        try:
            self._sock.send(data)
            self.stats["sent"] += 1
        except ConnectionRefusedError:
            self._connected = False
        except BlockingIOError:
            pass  # socket buffer full: this cycle's datagram is lost, the watchdog sees it
