"""Arm emulator: serves the GJS1 joint stream over UDP, backed by a pluggable joint twin."""

from __future__ import annotations

import argparse
import asyncio
import sys
import time

import numpy as np

from cell.dry_run.emulators.faults import (
    Faults,
    announce_ready,
    check_bind_host,
    emulator_parser,
    run_emulator,
    start_control_port,
)
from cell.dry_run.emulators.twin import JointTwin, make_twin, twin_spec
from cell.dry_run.kinematics import HOME_Q
from cell.hardware import joint_stream as gjs
from cell.hardware.registers import load_registers
from models import args as cli
from models.errors import HardwareError
from models.schema import Vector

JOINT_LIMIT_RAD = 2 * np.pi


class ArmEmulator(asyncio.DatagramProtocol):
    """The GJS1 server side: command in, twin step, one state out.

    Run ``python -m cell.dry_run.emulators.arm --port 0``; it prints ``READY {"device":
    "arm", "port": ..., "control_port": ...}`` once it listens. Each valid command advances
    the twin over the time since the previous one (under the previous references), applies
    the new references and answers with one state datagram (see ``cell.hardware.joint_stream``).

    Its own communication timeout (``[arm] comm_timeout_s`` of the register file, at least two
    of the controller's periods): when no valid command came for that long, the arm holds its
    measured position from that instant on (references frozen, feed-forward zero) and sets
    status bit2 until the next command; the control port's ``stats`` reports ``holding``.

    The twin is stepped one control period ahead right after each answer, under the
    references just applied, while the controller works on its next cycle; a command that
    comes on time then finds the state ready and is answered at once, and only a late one
    (more than half a period after the twin's time) waits for the twin to catch up. The
    twin simulates the same stretches of time under the same references as when stepped on
    arrival (the commands hold over the period they rule), without the step on the reply path.
    """

    def __init__(self, twin: JointTwin, faults: Faults, comm_timeout_s: float = 0.02):
        """Build the emulator.

        Args:
            twin: The joint twin that moves.
            faults: The injected faults (shared with the control port).
            comm_timeout_s: Without a valid command for this long the arm holds [s].
        """
        self.twin, self.faults, self.comm_timeout_s = twin, faults, comm_timeout_s
        self.period_s = 0.002
        self.transport: asyncio.DatagramTransport | None = None
        self.q_ref = np.array(twin.q, dtype=float)
        self.qd_ff = np.zeros(6)
        self.t_last = time.monotonic()
        self.t_twin = self.t_last
        """Monotonic time up to which the twin has been simulated [s]."""
        self.last_seq: int | None = None
        self.peer = None
        self.seq = 0
        self.frozen: bytes | None = None
        self.enabled = False
        self.rejected = False
        self.counts = {"commands": 0, "malformed": 0, "out_of_order": 0, "rejected": 0}
        self.q_ref_min = np.full(6, np.inf)
        self.q_ref_max = np.full(6, -np.inf)
        self.max_step = np.zeros(6)  # largest change between consecutive enabled references
        self._prev_enabled_ref: np.ndarray | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def timeout_s(self) -> float:
        """The communication timeout in force [s]: the file's, at least two controller periods."""
        return max(self.comm_timeout_s, 2.0 * self.period_s)

    def stats(self) -> dict:
        """Return the wire statistics and the arm's state now, for the control port."""
        now = time.monotonic()
        self._advance_to(now)
        seen = bool(np.all(np.isfinite(self.q_ref_min)))
        return {
            "q": self.twin.q.tolist(),
            "holding": now - self.t_last > self.timeout_s(),
            "comm_timeout_s": self.timeout_s(),
            **self.counts,
            "q_ref_min": self.q_ref_min.tolist() if seen else None,
            "q_ref_max": self.q_ref_max.tolist() if seen else None,
            "max_step_rad": self.max_step.tolist(),
        }

    def datagram_received(self, data: bytes, addr) -> None:
        now = time.monotonic()
        try:
            cmd = gjs.unpack_command(data)
        except HardwareError:
            self.counts["malformed"] += 1
            return
        if addr != self.peer:  # a new controller session: its counter starts afresh
            self.peer, self.last_seq, self.frozen, self._prev_enabled_ref = addr, None, None, None
            self.enabled = False
        if not gjs.seq_newer(cmd.seq, self.last_seq):
            self.counts["out_of_order"] += 1
            return
        if self.faults.stall and self.frozen is not None:
            self._send(self.frozen, addr)
            return
        self.last_seq = cmd.seq
        self.counts["commands"] += 1
        period = self.period_s = max(cmd.period_us * 1e-6, 1e-5)
        timed_out = now - self.t_last > self.timeout_s()
        if now - self.t_twin > 0.5 * period:  # late (or first) command: bring the twin up to now first
            self._advance_to(now)
        self.t_last = now
        q_ref = np.asarray(cmd.q_ref)
        qd_ff = np.asarray(cmd.qd_ff)
        self.enabled = bool(cmd.flags & gjs.FLAG_ENABLE)
        self.rejected = not (
            np.all(np.isfinite(q_ref)) and np.all(np.isfinite(qd_ff)) and np.all(np.abs(q_ref) <= JOINT_LIMIT_RAD)
        )
        if self.rejected:
            self.counts["rejected"] += 1
        elif self.enabled:
            self.q_ref, self.qd_ff = q_ref, qd_ff
            np.minimum(self.q_ref_min, q_ref, out=self.q_ref_min)
            np.maximum(self.q_ref_max, q_ref, out=self.q_ref_max)
            if self._prev_enabled_ref is not None:
                np.maximum(self.max_step, np.abs(q_ref - self._prev_enabled_ref), out=self.max_step)
            self._prev_enabled_ref = q_ref
        else:
            self.q_ref, self.qd_ff = self.twin.q.copy(), np.zeros(6)
            self._prev_enabled_ref = None
        status = gjs.STATUS_ENABLED if self.enabled else 0
        if self.faults.fault:
            status |= gjs.STATUS_FAULT
        if timed_out:
            status |= gjs.STATUS_TIMEOUT
        if self.rejected:
            status |= gjs.STATUS_REJECTED
        self.seq += 1
        reply = gjs.pack_state(status, self.seq, cmd.seq, time.monotonic_ns(), cmd.t_send_ns, self.twin.q, self.twin.qd)
        self.frozen = reply
        self._send(reply, addr)
        self._step(not self.enabled or self.faults.fault, period)  # ahead, off the reply path

    def _advance_to(self, now: float) -> None:
        """Simulate the twin up to ``now``: under the references until the timeout, holding after."""
        if now <= self.t_twin:
            return
        hold = not self.enabled or self.faults.fault
        t_hold = self.t_last + self.timeout_s()
        if self.t_twin < t_hold:
            run = min(now, t_hold) - self.t_twin
            self._step(hold, run)
        if now > self.t_twin:
            self._step(True, now - self.t_twin)

    def _step(self, hold: bool, dt: float) -> None:
        """Advance the twin ``dt`` [s] under the current references, or holding where it is."""
        self.twin.step(self.twin.q.copy() if hold else self.q_ref, np.zeros(6) if hold else self.qd_ff, dt)
        self.t_twin += dt

    def _send(self, reply: bytes, addr) -> None:
        if self.transport is None or self.faults.drop():
            return
        if self.faults.delay_s > 0.0:
            asyncio.get_running_loop().call_later(self.faults.delay_s, self.transport.sendto, reply, addr)
        else:
            self.transport.sendto(reply, addr)


async def serve(args: argparse.Namespace) -> None:
    """Bind the GJS1 port and the control port, print READY, serve until killed."""
    host = check_bind_host(args.host, args.allow_non_loopback)
    faults = Faults()
    faults.update({"delay_s": args.delay_s, "drop_prob": args.drop_prob})  # validated
    twin = make_twin(args.twin, args.q0)
    emu = ArmEmulator(twin, faults, load_registers(args.registers).arm.comm_timeout_s)
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(lambda: emu, local_addr=(host, args.port))
    port = transport.get_extra_info("sockname")[1]
    control = await start_control_port(faults, emu.stats, args.control_port)
    announce_ready({"device": "arm", "port": port, "control_port": control})
    await asyncio.Event().wait()


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point of the arm emulator."""
    ap = emulator_parser(__doc__.splitlines()[0], "GJS1 UDP port")
    ap.add_argument("--twin", type=twin_spec, default="first-order", help="'first-order' or 'module:factory'")
    q0 = cli.arg(Vector[6, -JOINT_LIMIT_RAD, JOINT_LIMIT_RAD], "q0_rad")
    ap.add_argument("--q0", type=q0, default=tuple(HOME_Q), help="start pose, 6 comma-separated angles [rad]")
    args = ap.parse_args(argv)
    return run_emulator(serve, args)


if __name__ == "__main__":
    sys.exit(main())
