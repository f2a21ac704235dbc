"""Live view of a running episode: ``update`` hands over the state, a thread pushes it at a capped rate."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Mapping

import numpy as np

from cell.scene import CellScene
from cell.viewer.server import DEFAULT_HOST, DEFAULT_PORT, CellViewer
from models.errors import ConfigError, check_range
from models.process import BAND_MM

DEFAULT_RATE_HZ = 10.0
"""Pushes per second to the browser by default (arm, heatmap and panel together)."""


def _fields(obj) -> dict:
    """A value type (dataclass, NamedTuple, mapping) as a plain dict; {} for None."""
    if obj is None:
        return {}
    if dataclasses.is_dataclass(obj):
        return dataclasses.asdict(obj)
    if hasattr(obj, "_asdict"):
        return obj._asdict()
    if isinstance(obj, Mapping):
        return dict(obj)
    raise ConfigError(f"expected a dataclass, NamedTuple or mapping; got {type(obj).__name__}")


def _format(values: dict) -> str:
    return " · ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in values.items())


class LiveViewer:
    """The viewer the episode runner feeds while it simulates.

    ``update`` only stores references to the newest state and returns (about 0.25 us), so
    it may be called every control step; a daemon thread wakes at most ``rate_hz`` times a
    second and pushes the newest state it finds: the arm pose (if it moved), the heatmap
    tiles holding a vertex whose thickness changed, time, process parameters, sandpaper
    state and per-zone means over the zone's vertices. States between two pushes are
    dropped, never queued, so a slow browser cannot slow the simulation. The arrays are
    read by the push thread later, so an array the caller changes in place (a
    ThicknessField's ``thickness_mm``) is fine; a frame may then mix two steps.

    Use from the episode runner::

        live = LiveViewer(scene, target_mm, zone)
        print(f"viewer at {live.url}")
        ...  # each control step:
        live.update(field.thickness_mm, plant.qpos[:6], params, paper_state, plant.data.time)
        ...
        live.close()

    Args:
        scene: The cell scene of the episode.
        target_mm: Target residual per vertex [mm], (V,); NaN where uncoated.
        zone: Zone label per vertex, (V,), for the per-zone panel; None hides it.
        host: Interface to bind.
        port: Port to listen on.
        rate_hz: Largest push rate [Hz], 1-30.
        band_mm: Width of the tolerance band [mm].
    """

    def __init__(
        self,
        scene: CellScene,
        target_mm,
        zone=None,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        rate_hz: float = DEFAULT_RATE_HZ,
        band_mm: float = BAND_MM,
    ) -> None:
        self.period_s = 1.0 / check_range("live.rate_hz", rate_hz, 1.0, 30.0, "Hz")
        self.viewer = CellViewer(scene, target_mm, host, port, band_mm)
        self._zones = None if zone is None else self._zone_index(zone)
        gui = self.viewer.server.gui
        with gui.add_folder("Live", order=2):
            self.status_md = gui.add_markdown("waiting for the episode")
        with gui.add_folder("Zones", order=3):
            self.zones_md = gui.add_markdown("")
        self._slots: dict = dict.fromkeys(("thickness", "q", "process", "paper", "time_s"))
        self._version = self._taken = 0
        self._shown_q = None
        self._error: Exception | None = None
        self.pushes = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="grindcell-live-view", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The address to open in a browser on this machine."""
        return self.viewer.url

    def update(self, thickness_mm=None, q=None, process=None, paper=None, time_s: float | None = None) -> None:
        """Hand over the newest episode state; returns at once, the push happens later.

        Args:
            thickness_mm: Coating thickness per vertex [mm], (V,), or None to keep the last.
            q: The six arm joint angles [rad], or None to keep the last.
            process: Current process parameters (models.process.ProcessParams or a mapping).
            paper: Current sandpaper state (models.sandpaper.SandpaperState or a mapping).
            time_s: Episode time [s].
        """
        if self._error is not None:
            raise ConfigError(f"the live view stopped on a bad state: {self._error}") from self._error
        # No lock: one writer (the caller), and each slot store is atomic under the GIL.
        s = self._slots
        if thickness_mm is not None:
            s["thickness"] = thickness_mm
        if q is not None:
            s["q"] = q
        if process is not None:
            s["process"] = process
        if paper is not None:
            s["paper"] = paper
        if time_s is not None:
            s["time_s"] = time_s
        self._version += 1

    def _take(self) -> dict | None:
        """A snapshot of the slots if anything arrived since the last one, else None."""
        version = self._version
        if version == self._taken:
            return None
        self._taken = version
        return dict(self._slots)

    def _loop(self) -> None:
        due = time.monotonic()
        while True:
            due = max(due + self.period_s, time.monotonic())  # a late push does not cause a burst
            if self._stop.wait(max(due - time.monotonic(), 0.0)):
                return
            state = self._take()
            if state is not None:
                try:
                    self._push(state)
                except Exception as exc:  # surfaced by the caller's next update()
                    self._error = exc
                    return

    def _push(self, s: dict) -> None:
        v = self.viewer
        if s["q"] is not None and (self._shown_q is None or not np.array_equal(s["q"], self._shown_q)):
            self._shown_q = np.array(s["q"], dtype=float)
            v.arm.set_q(self._shown_q)
        if s["thickness"] is not None and v.set_thickness(s["thickness"]) and self._zones is not None:
            self.zones_md.content = self._zone_table(v.thickness_mm)
        t = s["time_s"]
        lines = [f"**t = {t:.1f} s**" if t is not None else "**t = ?**"]
        if s["process"] is not None:
            lines.append("process: " + _format(_fields(s["process"])))
        if s["paper"] is not None:
            lines.append("sandpaper: " + _format(_fields(s["paper"])))
        text = "  \n".join(lines)
        if text != self.status_md.content:
            self.status_md.content = text
        self.pushes += 1

    def _zone_index(self, zone) -> tuple:
        """Coated vertices with a zone, their zone labels, each vertex's label index and zone sizes."""
        z = np.asarray(zone)
        if z.shape != self.viewer.target_mm.shape:
            raise ConfigError(f"zone has shape {z.shape}; expected {self.viewer.target_mm.shape}")
        mask = (z >= 0) & np.isfinite(self.viewer.target_mm)
        labels, inv = np.unique(z[mask], return_inverse=True)
        return mask, labels, inv, np.maximum(np.bincount(inv, minlength=len(labels)), 1)

    def _zone_table(self, thickness: np.ndarray) -> str:
        mask, labels, inv, n = self._zones
        d = thickness[mask] - self.viewer.target_mm[mask]
        mean_abs = np.bincount(inv, np.abs(d), len(labels)) / n
        in_band = np.bincount(inv, (d >= 0) & (d <= self.viewer.band_mm), len(labels)) / n
        over = np.bincount(inv, d < 0, len(labels))
        rows = ["| zone | mean abs dev [um] | in band | over-ground |", "|---|---|---|---|"]
        for lab, m, b, o in zip(labels, mean_abs, in_band, over):
            rows.append(f"| {lab} | {1e3 * m:.1f} | {100 * b:.0f} % | {'**yes**' if o > 0 else 'no'} |")
        return "live, over every vertex of a zone:\n\n" + "\n".join(rows)

    def close(self) -> None:
        """Push the last state (unless the pusher stopped on an error), stop the thread and the server."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            state = self._take()
            if state is not None and self._error is None:
                self._push(state)
        finally:
            self.viewer.close()
