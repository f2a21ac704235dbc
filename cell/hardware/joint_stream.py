"""GJS1, the grindcell joint-streaming protocol between the controller and the arm (UDP).

Transport: UDP datagrams, one per message, little-endian, no fragmentation (120 and 128
bytes). The arm listens on a port (default 127.0.0.1:30210); the controller sends from an
ephemeral port on the same interface and the arm answers to the sender's address.

Command datagram (controller -> arm), ``COMMAND = struct("<4sBBHIQI6d6d")``, 120 bytes:

====== ========= ====== =====================================================
offset field     type   meaning
====== ========= ====== =====================================================
0      magic     4s     ``b"GJSC"``
4      version   u8     1
5      flags     u8     bit0 enable motion, bit1 fault reset
6      n_joints  u16    6
8      seq       u32    command counter, +1 every control cycle (wraps at 2**32)
12     t_send    u64    sender's monotonic clock at send [ns]
20     period    u32    controller's nominal period [us] (the arm's timeout base)
24     q_ref     6 f64  joint position references [rad]
72     qd_ff     6 f64  joint velocity feed-forward [rad/s]
====== ========= ====== =====================================================

State datagram (arm -> controller), ``STATE = struct("<4sBBHIIQQ6d6d")``, 128 bytes:

====== ========= ====== =====================================================
0      magic     4s     ``b"GJSS"``
4      version   u8     1
5      status    u8     bit0 enabled, bit1 fault, bit2 command timeout, bit3 command
                        rejected (not finite or beyond the arm's joint limits)
6      n_joints  u16    6
8      seq       u32    the arm's own state counter
12     echo_seq  u32    ``seq`` of the command this state answers
16     t_arm     u64    arm's monotonic clock when the state was sampled [ns]
24     echo_t    u64    ``t_send`` of that command (round-trip measurement) [ns]
32     q         6 f64  measured joint positions [rad]
80     qd        6 f64  measured joint velocities [rad/s]
====== ========= ====== =====================================================

Rules:
- The arm answers every valid command with exactly one state datagram, sampled after
  the command was applied. Datagrams with a bad magic, version, size or joint count are
  dropped without an answer; a command whose ``seq`` is not newer than the last applied
  one (modulo 2**32) is dropped as out of order. A command from a new sender address
  starts a new session (its ``seq`` is accepted whatever it is).
- Arm-side timeout: without a valid command for the arm's ``comm_timeout_s`` (register
  file ``[arm]``, 20 ms shipped; at least two of the controller's periods) the arm holds its
  position from that instant (references frozen at the measured q, feed-forward zero) and
  sets status bit2 until the next command arrives.
- Controller side: a state is fresh when its ``echo_seq`` is newer than the last fresh
  one; the controller reads without blocking and keeps only the newest datagram; the
  watchdog stops the cell when the newest fresh state answers a command sent longer ago than
  the arm's stall limit (``limits.toml``, 100 ms shipped).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

from models.errors import HardwareError

VERSION = 1
COMMAND_MAGIC = b"GJSC"
STATE_MAGIC = b"GJSS"
COMMAND = struct.Struct("<4sBBHIQI6d6d")
STATE = struct.Struct("<4sBBHIIQQ6d6d")
N_JOINTS = 6
DEFAULT_PORT = 30210

FLAG_ENABLE = 0x01
FLAG_RESET = 0x02
STATUS_ENABLED = 0x01
STATUS_FAULT = 0x02
STATUS_TIMEOUT = 0x04
STATUS_REJECTED = 0x08


class JointCommand(NamedTuple):
    """A decoded command datagram (units as in the module table)."""

    flags: int
    seq: int
    t_send_ns: int
    period_us: int
    q_ref: tuple[float, ...]
    qd_ff: tuple[float, ...]


class JointState(NamedTuple):
    """A decoded state datagram (units as in the module table)."""

    status: int
    seq: int
    echo_seq: int
    t_arm_ns: int
    echo_t_ns: int
    q: tuple[float, ...]
    qd: tuple[float, ...]


def pack_command(flags: int, seq: int, t_send_ns: int, period_us: int, q_ref: np.ndarray, qd_ff: np.ndarray) -> bytes:
    """Encode a command datagram; ``q_ref`` and ``qd_ff`` are (6,) [rad], [rad/s]."""
    return COMMAND.pack(
        COMMAND_MAGIC,
        VERSION,
        flags,
        N_JOINTS,
        seq & 0xFFFFFFFF,
        t_send_ns,
        period_us,
        *map(float, q_ref),
        *map(float, qd_ff),
    )


def unpack_command(data: bytes) -> JointCommand:
    """Decode a command datagram; raises HardwareError on a malformed one."""
    if len(data) != COMMAND.size:
        raise HardwareError(f"GJS1 command is {COMMAND.size} bytes; got {len(data)}")
    f = COMMAND.unpack(data)
    if f[0] != COMMAND_MAGIC or f[1] != VERSION or f[3] != N_JOINTS:
        raise HardwareError(f"GJS1 command header {f[0]!r} v{f[1]} n={f[3]}; expected GJSC v1 n=6")
    return JointCommand(f[2], f[4], f[5], f[6], f[7:13], f[13:19])


def pack_state(status: int, seq: int, echo_seq: int, t_arm_ns: int, echo_t_ns: int, q, qd) -> bytes:
    """Encode a state datagram; ``q`` and ``qd`` are (6,) [rad], [rad/s]."""
    return STATE.pack(
        STATE_MAGIC,
        VERSION,
        status,
        N_JOINTS,
        seq & 0xFFFFFFFF,
        echo_seq & 0xFFFFFFFF,
        t_arm_ns,
        echo_t_ns,
        *map(float, q),
        *map(float, qd),
    )


def unpack_state(data: bytes) -> JointState:
    """Decode a state datagram; raises HardwareError on a malformed one."""
    if len(data) != STATE.size:
        raise HardwareError(f"GJS1 state is {STATE.size} bytes; got {len(data)}")
    f = STATE.unpack(data)
    if f[0] != STATE_MAGIC or f[1] != VERSION or f[3] != N_JOINTS:
        raise HardwareError(f"GJS1 state header {f[0]!r} v{f[1]} n={f[3]}; expected GJSS v1 n=6")
    return JointState(f[2], f[4], f[5], f[6], f[7], f[8:14], f[14:20])


def seq_newer(a: int, b: int | None) -> bool:
    """Return True when counter ``a`` is newer than ``b`` modulo 2**32 (None: always)."""
    if b is None:
        return True
    return 0 < ((a - b) & 0xFFFFFFFF) < 0x80000000
