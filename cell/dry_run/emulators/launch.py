"""Start and stop the device emulators as child processes on loopback."""

from __future__ import annotations

import json
import os
import selectors
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from cell.dry_run.emulators.faults import control_request
from models.errors import HardwareError, unknown_name

_REPO = Path(__file__).resolve().parents[3]
_MODULES = {
    "arm": ("cell.dry_run.emulators.arm", ()),
    "spindle": ("cell.dry_run.emulators.modbus_device", ("--device", "spindle")),
    "actuator": ("cell.dry_run.emulators.modbus_device", ("--device", "actuator")),
}
DEVICES = tuple(_MODULES)


@dataclass
class EmulatorProcess:
    """A running emulator: its process, its protocol port and its control port."""

    device: str
    proc: subprocess.Popen
    stderr: object = None
    port: int = 0
    control_port: int = 0

    @property
    def pid(self) -> int:
        """Process id."""
        return self.proc.pid

    def faults(self, **faults: float | bool) -> dict:
        """Set injected faults (``delay_s``, ``drop_prob``, ``fault``, ``stall``)."""
        return control_request(self.control_port, {"op": "faults", **faults})["faults"]

    def stats(self) -> dict:
        """Return what the emulator received on the wire."""
        return control_request(self.control_port, {"op": "stats"})["stats"]

    def kill(self) -> None:
        """Kill the process at once (SIGKILL), as a crashed device."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=5)

    def stderr_tail(self, n: int = 2000) -> str:
        """Return the last ``n`` characters the emulator wrote to stderr."""
        if self.stderr is None or self.stderr.closed:
            return ""
        self.stderr.seek(0)
        return self.stderr.read().decode(errors="replace")[-n:]

    def _release(self) -> None:
        for f in (self.proc.stdout, self.stderr):
            if f is not None and not f.closed:
                f.close()

    def stop(self) -> None:
        """Terminate the process, killing it if it does not exit within 2 s."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=2)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._release()


def spawn_emulator(device: str, *args: str) -> EmulatorProcess:
    """Start the emulator of ``device`` (``arm``, ``spindle``, ``actuator``) without waiting.

    Args:
        device: Which emulator.
        *args: Extra command-line arguments, e.g. ``"--delay-s", "0.01"``.
    """
    if device not in _MODULES:
        raise unknown_name("emulator", device, _MODULES)
    module, fixed = _MODULES[device]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(_REPO), env.get("PYTHONPATH")) if p)
    err = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        [sys.executable, "-m", module, *fixed, *args],
        stdout=subprocess.PIPE,
        stderr=err,
        env=env,
        cwd=_REPO,
        start_new_session=True,  # a terminal's Ctrl-C goes to the dry run, which stops the cell through them
    )
    return EmulatorProcess(device, proc, err)


def wait_ready(emu: EmulatorProcess, timeout_s: float = 20.0) -> EmulatorProcess:
    """Wait for the emulator's READY line and record its ports; raises HardwareError."""
    sel = selectors.DefaultSelector()
    sel.register(emu.proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    line = b""
    while not line.endswith(b"\n"):
        left = deadline - time.monotonic()
        if left <= 0 or not sel.select(left):
            emu.stop()
            raise HardwareError(f"{emu.device} emulator gave no READY line within {timeout_s:g} s")
        chunk = os.read(emu.proc.stdout.fileno(), 4096)
        if not chunk:
            break
        line += chunk
    sel.close()
    text = line.decode(errors="replace").strip()
    if not text.startswith("READY "):
        tail = emu.stderr_tail()
        emu.stop()
        raise HardwareError(f"{emu.device} emulator failed to start: {text!r} {tail}")
    info = json.loads(text[6:])
    emu.port, emu.control_port = int(info["port"]), int(info["control_port"])
    return emu


class EmulatorSet:
    """The three emulators of the cell, started together; a context manager that stops them."""

    def __init__(self, extra: dict[str, tuple[str, ...]] | None = None, rt_priority: int = 0):
        """Start arm, spindle and actuator emulators on free loopback ports.

        Args:
            extra: Extra arguments per device, e.g. ``{"arm": ("--twin", "m:f")}``.
            rt_priority: 1-99 runs the emulators under SCHED_FIFO at this priority (they stand
                for devices with their own processors, which a shared machine's other jobs
                never delay); 0 keeps the normal scheduler. ``scheduling`` says what the OS
                granted.
        """
        extra = extra or {}
        self.emulators: dict[str, EmulatorProcess] = {}
        self.scheduling = "normal"
        try:
            for d in DEVICES:
                self.emulators[d] = spawn_emulator(d, *extra.get(d, ()))
                if rt_priority:
                    self._realtime(self.emulators[d].pid, rt_priority)
            for emu in self.emulators.values():
                wait_ready(emu)
        except BaseException:
            self.close()
            raise

    def _realtime(self, pid: int, priority: int) -> None:
        try:
            os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
            self.scheduling = f"SCHED_FIFO {priority}"
        except (OSError, AttributeError) as exc:
            self.scheduling = f"normal (SCHED_FIFO {priority} refused: {exc})"

    def __getitem__(self, device: str) -> EmulatorProcess:
        return self.emulators[device]

    def close(self) -> None:
        """Stop every emulator still running."""
        for emu in self.emulators.values():
            emu.stop()

    def __enter__(self) -> EmulatorSet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
