"""Per-cycle dry-run log in memory, written atomically to HDF5 (temporary file, then rename)."""

from __future__ import annotations

import json
import operator
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import h5py
import numpy as np

from cell.hardware.specs import InterfaceSpec
from models.errors import RecordingError
from models.outputs import atomic_write

FORMAT = "grindcell-hil-log"
FORMAT_VERSION = 2
PHASES = {"handshake": 0, "approach": 1, "run": 2, "finish": 3, "safe_stop": 4}


class HilLog:
    """Growable per-cycle arrays; ``save`` writes them in one atomic step.

    File layout (``format = "grindcell-hil-log"``, ``format_version = 2``; version 1 had no
    ``wake_s``):

    - ``/cycles/{index, t_s, t_mono_s, work_s, wake_s, phase}``: one row per control cycle;
      ``t_s`` from the first cycle [s], ``t_mono_s`` the monotonic clock [s] (to compare with
      outside events), ``work_s`` the cycle's compute time [s], ``wake_s`` its wake-up
      latency (start minus the deadline it slept to) [s], ``phase`` the code in ``PHASES``.
    - ``/state/values`` (N, S) with attribute ``names`` (state interfaces) and ``units``.
    - ``/command/requested`` and ``/command/sent`` (N, C) with ``names`` and ``units``.
    - ``/events/supervisor`` and ``/events/watchdog``: one JSON object per event (strings).
    - root attributes: run metadata, plus ``report`` (the JSON report).
    """

    def __init__(
        self,
        state_specs: Sequence[InterfaceSpec],
        command_specs: Sequence[InterfaceSpec],
        capacity: int = 4096,
    ):
        """Allocate the log.

        Args:
            state_specs: State interfaces, in column order.
            command_specs: Command interfaces, in column order.
            capacity: Initial number of rows (doubles when full).
        """
        self.state_specs, self.command_specs = tuple(state_specs), tuple(command_specs)
        self.state_names = [s.name for s in self.state_specs]
        self.command_names = [s.name for s in self.command_specs]
        self._state_row = operator.itemgetter(*self.state_names)
        self._command_row = operator.itemgetter(*self.command_names)
        self.n = 0
        self._alloc(capacity)

    def _alloc(self, capacity: int) -> None:
        ns, nc = len(self.state_names), len(self.command_names)
        old = getattr(self, "cols", None)
        self.cols = {
            "t_s": np.zeros(capacity),
            "t_mono_s": np.zeros(capacity),
            "work_s": np.zeros(capacity),
            "wake_s": np.zeros(capacity),
            "phase": np.zeros(capacity, dtype=np.int8),
            "state": np.zeros((capacity, ns)),
            "requested": np.zeros((capacity, nc)),
            "sent": np.zeros((capacity, nc)),
        }
        if old is not None:
            for k, v in old.items():
                self.cols[k][: self.n] = v[: self.n]

    def append(
        self,
        t_s: float,
        t_mono_s: float,
        wake_s: float,
        phase: int,
        state: Mapping[str, float],
        requested: Mapping[str, float],
        sent: Mapping[str, float],
    ) -> None:
        """Record one cycle (its compute time is set afterwards with ``set_work``)."""
        if self.n == len(self.cols["t_s"]):
            self._alloc(2 * self.n)
        i, c = self.n, self.cols
        c["t_s"][i], c["t_mono_s"][i], c["wake_s"][i], c["phase"][i] = t_s, t_mono_s, wake_s, phase
        c["state"][i] = self._state_row(state)
        try:
            c["requested"][i] = self._command_row(requested)
        except KeyError:  # a partial request: the missing interfaces kept their last value
            c["requested"][i] = [requested.get(n, np.nan) for n in self.command_names]
        c["sent"][i] = self._command_row(sent)
        self.n += 1

    def set_work(self, work_s: float) -> None:
        """Set the compute time [s] of the last recorded cycle."""
        self.cols["work_s"][self.n - 1] = work_s

    def column(self, group: str, name: str) -> np.ndarray:
        """Return one interface's column (``group`` is state, requested or sent)."""
        names = self.state_names if group == "state" else self.command_names
        return self.cols[group][: self.n, names.index(name)]

    def save(self, path: str | Path, events: Mapping[str, Sequence[dict]], attrs: Mapping) -> Path:
        """Write the log to ``path`` atomically and return the path.

        Args:
            path: Target ``.h5`` file; its folder is created.
            events: Lists of JSON-able event dicts by kind (``supervisor``, ``watchdog``).
            attrs: Run metadata (JSON-able values).
        """
        path = Path(path)
        n, c = self.n, self.cols

        def write(tmp: Path) -> None:
            with h5py.File(tmp, "w") as f:
                f.attrs["format"] = FORMAT
                f.attrs["format_version"] = FORMAT_VERSION
                f.attrs["phases"] = json.dumps(PHASES)
                for k, v in attrs.items():
                    f.attrs[k] = v if isinstance(v, int | float | str) else json.dumps(v)
                g = f.create_group("cycles")
                g["index"] = np.arange(n)
                for k in ("t_s", "t_mono_s", "work_s", "wake_s", "phase"):
                    g[k] = c[k][:n]
                for group, key, specs in (
                    ("state", "values", self.state_specs),
                    ("command", "requested", self.command_specs),
                    ("command", "sent", self.command_specs),
                ):
                    src = "state" if group == "state" else key
                    d = f.require_group(group).create_dataset(key, data=c[src][:n])
                    d.attrs["names"] = [s.name for s in specs]
                    d.attrs["units"] = [s.unit for s in specs]
                ev = f.create_group("events")
                for kind, rows in events.items():
                    ev[kind] = np.array([json.dumps(r) for r in rows], dtype=h5py.string_dtype())
                f.flush()
                os.fsync(f.id.get_vfd_handle())

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, write)
        except OSError as exc:
            raise RecordingError(f"cannot write HIL log {path}: {exc}") from exc
        return path


def read_log(path: str | Path) -> dict:
    """Read a HIL log back into plain arrays (for tests and tools).

    Returns:
        ``{"attrs", "cycles", "state", "state_names", "sent", "requested", "command_names",
        "events"}``.
    """
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise RecordingError(f"{path} is not a {FORMAT} file")
            return {
                "attrs": dict(f.attrs),
                "cycles": {k: f["cycles"][k][()] for k in f["cycles"]},
                "state": f["state/values"][()],
                "state_names": [str(s) for s in f["state/values"].attrs["names"]],
                "sent": f["command/sent"][()],
                "requested": f["command/requested"][()],
                "command_names": [str(s) for s in f["command/sent"].attrs["names"]],
                "events": {k: [json.loads(s) for s in f["events"][k].asstr()[()]] for k in f["events"]},
            }
    except OSError as exc:
        raise RecordingError(f"cannot read HIL log {path}: {exc}") from exc
