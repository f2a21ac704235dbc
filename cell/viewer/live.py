"""Live view of a running episode: ``update`` hands over the state, a separate process pushes it."""

from __future__ import annotations

import dataclasses
import multiprocessing
import threading
import time
from collections.abc import Mapping

import numpy as np

from cell.listen import DEFAULT_HOST, DEFAULT_PORT, check_bind
from cell.scene import CellScene
from cell.viewer.arm import joint_angles
from cell.viewer.live_push import Frame, serve
from cell.viewer.server import check_thickness
from models.errors import ConfigError, GrindcellError, check_range
from models.process import BAND_MM

DEFAULT_RATE_HZ = 12.0
"""Pushes per second to the browser by default (arm, heatmap and panel together): above the 10
the view must keep up, so that a late or skipped frame does not take it below."""
START_TIMEOUT_S = 120.0
"""Longest wait for the push process to import, build the scene and listen [s]."""
STOP_TIMEOUT_S = 10.0
"""Longest wait for the push process to show the last frame and stop [s]."""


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


def status_markdown(s: dict) -> str:
    """The Live panel's text for a snapshot of the slots: time, process parameters, sandpaper state."""
    t = s["time_s"]
    lines = [f"**t = {t:.1f} s**" if t is not None else "**t = ?**"]
    if s["process"] is not None:
        lines.append("process: " + _format(_fields(s["process"])))
    if s["paper"] is not None:
        lines.append("sandpaper: " + _format(_fields(s["paper"])))
    return "  \n".join(lines)


class LiveViewer:
    """The viewer the episode runner feeds while it simulates.

    ``update`` only stores references to the newest state and returns (about 0.25 us), so
    it may be called every control step. The viewer itself (viser server, colour look-up,
    GLB encoding, websocket traffic) runs in a separate process (live_push.serve), so its
    work never holds this process's GIL. A daemon thread here wakes at most ``rate_hz``
    times a second and, if the state changed and the push process has taken the last frame,
    hands over the newest one: the thickness field copied into shared memory (0.8 MB for
    100k vertices), joint angles and panel text through a pipe. The push process then shows
    the arm pose (if it moved), the heatmap tiles holding a vertex whose thickness changed,
    time, process parameters, sandpaper state and per-zone means over the zone's vertices.
    States between two frames are dropped, never queued, so a slow browser cannot slow the
    simulation. The arrays are read by the thread later, so an array the caller changes in
    place (a ThicknessField's ``thickness_mm``) is fine; a frame may then mix two steps.

    The push process is started with ``spawn``, so a script that makes a LiveViewer must
    guard its entry point with ``if __name__ == "__main__":`` (the grindcell CLI does).
    Construction waits until the viewer listens (a few seconds: imports and the scene).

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
        check_bind(host, port)
        self._n = len(scene.mesh_mm.vertices)
        ctx = multiprocessing.get_context("spawn")  # fork is unsafe in a process with threads
        shared = ctx.RawArray("d", self._n)
        self._shared = np.frombuffer(shared, dtype=float)
        self._free = ctx.Semaphore(1)
        self._pushes = ctx.RawValue("q", 0)
        frames_in, self._frames = ctx.Pipe(duplex=False)
        self._replies, replies_out = ctx.Pipe(duplex=False)
        args = (scene, target_mm, zone, host, port, band_mm, frames_in, replies_out, shared, self._free, self._pushes)
        self._process = ctx.Process(target=serve, args=args, name="grindcell-live-view", daemon=True)
        self._process.start()
        frames_in.close()  # the push process holds these ends now; each side sees EOF when the other goes
        replies_out.close()
        self._url, self._port = self._await_ready()
        self.status_text = self.zones_text = ""
        self._slots: dict = dict.fromkeys(("thickness", "q", "process", "paper", "time_s"))
        self._version = self._taken = 0
        self._error: Exception | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="grindcell-live-view", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The address to open in a browser on this machine."""
        return self._url

    @property
    def port(self) -> int:
        """The port the viewer listens on (the next free one if the one asked for was busy)."""
        return self._port

    @property
    def pid(self) -> int:
        """Process id of the push process."""
        return self._process.pid

    @property
    def pushes(self) -> int:
        """Frames the push process has shown so far."""
        return self._pushes.value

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
            err = self._error
            if isinstance(err, ConfigError):
                raise ConfigError(f"the live view stopped on a bad state: {err}") from err
            raise GrindcellError(f"the live view stopped: {err}") from err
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

    def _await_ready(self) -> tuple[str, int]:
        """Wait for the push process's first reply: its address, or the error it stopped on."""
        end = time.monotonic() + START_TIMEOUT_S
        while not self._replies.poll(0.1):
            if not self._process.is_alive() or time.monotonic() > end:
                self._process.terminate()
                raise GrindcellError(f"the live view's push process did not start (exit code {self._process.exitcode})")
        reply = self._replies.recv()
        if reply[0] != "ready":
            self._process.join(timeout=STOP_TIMEOUT_S)
            raise reply[1]
        return reply[1], reply[2]

    def _read_replies(self) -> None:
        """Take what the push process said since the last call: panel texts, or the error it stopped on."""
        try:
            while self._replies.poll():
                reply = self._replies.recv()
                if reply[0] == "shown":
                    self.status_text, self.zones_text = reply[1], reply[2]
                elif reply[0] == "error" and self._error is None:
                    self._error = reply[1]
        except (EOFError, OSError):
            if self._error is None:
                self._process.join(timeout=1.0)
                self._error = GrindcellError(f"the push process exited (exit code {self._process.exitcode})")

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
            due = max(due + self.period_s, time.monotonic())  # a late frame does not cause a burst
            if self._stop.wait(max(due - time.monotonic(), 0.0)):
                return
            self._read_replies()
            if self._error is not None:
                return
            if self._version == self._taken or not self._free.acquire(timeout=self.period_s):
                continue  # nothing new, or the push process is still drawing the last frame
            try:
                self._send(self._take())
            except Exception as exc:  # surfaced by the caller's next update()
                self._error = exc
                return

    def _send(self, s: dict) -> None:
        """Hand one snapshot to the push process (which must have released ``_free``)."""
        try:
            th = s["thickness"]
            if th is not None:
                np.copyto(self._shared, check_thickness(th, self._n))
            q = None if s["q"] is None else tuple(joint_angles(s["q"]).tolist())
            self._frames.send(Frame(th is not None, q, status_markdown(s)))
        except BaseException:
            self._free.release()
            raise

    def close(self) -> None:
        """Push the last state (unless the view stopped on an error), then stop the thread and the push process."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        try:
            self._read_replies()
            if self._error is None and self._version != self._taken and self._free.acquire(timeout=STOP_TIMEOUT_S):
                self._send(self._take())
        finally:
            try:
                self._frames.send(None)
            except OSError:  # the push process is gone already
                pass
            end = time.monotonic() + STOP_TIMEOUT_S
            while self._process.is_alive() and time.monotonic() < end:
                self._process.join(timeout=0.05)
                self._read_replies()  # keeps the reply pipe from filling while the process stops
            if self._process.is_alive():
                self._process.terminate()
                self._process.join()
            self._read_replies()
            self._frames.close()
            self._replies.close()
