"""Replay of an episode recording: timeline slider, play and pause, pass steps, zone panel."""

from __future__ import annotations

import json
import threading
import time

import numpy as np

from cell.area import mesh_vertex_areas
from cell.recording import LoadedRecording
from cell.scene import SceneConfig, build_scene
from cell.viewer.overlays import draw_overlays
from cell.viewer.server import DEFAULT_HOST, DEFAULT_PORT, CellViewer, cabin_trimesh
from cell.viewer.timeline import Timeline, pass_markdown, surface_stats, zone_stats, zone_table_markdown
from models.process import BAND_MM

SPEEDS = ("1x", "5x", "20x", "100x", "500x")
"""Replay speeds offered (recorded seconds per wall-clock second)."""
PLAY_PERIOD_S = 0.1
"""Wall-clock period of the play loop [s] (10 frames per second)."""


def scene_config_of(rec: LoadedRecording) -> SceneConfig:
    """The SceneConfig a recording was made with, read from its ``config`` attribute.

    The episode runner stores its configuration as JSON; a ``scene`` object in it whose keys
    are SceneConfig fields is used, other keys are ignored, and anything missing or
    unreadable falls back to the defaults (the layout only places the part in the cell).
    """
    try:
        cfg = json.loads(rec.attrs.get("config", "{}"))
    except (TypeError, ValueError):
        cfg = {}
    scene = cfg.get("scene", {}) if isinstance(cfg, dict) else {}
    known = set(SceneConfig.__dataclass_fields__) - {"visual_mesh"}
    kw = (
        {k: tuple(v) if isinstance(v, list) else v for k, v in scene.items() if k in known}
        if isinstance(scene, dict)
        else {}
    )
    return SceneConfig(**kw, visual_mesh=False)


class ReplayViewer:
    """A CellViewer that replays a recording: the arm and the heatmap follow the timeline.

    The GUI has a time slider, play / pause with a speed choice, steps to the previous and
    next pass end, the pass in progress (process parameters, sandpaper state) and a table of
    per-zone statistics at the time shown, gauge figures beside the zone's area figures, with
    the whole coated surface's area figures under it (timeline.zone_stats and surface_stats;
    at the end they equal the episode summary).

    Args:
        rec: The loaded recording (cell.recording.load_recording).
        host: Interface to bind.
        port: Port to listen on.
        band_mm: Width of the tolerance band [mm].
    """

    def __init__(
        self, rec: LoadedRecording, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, band_mm: float = BAND_MM
    ) -> None:
        self.rec = rec
        mesh = cabin_trimesh(rec.mesh["vertices_mm"], rec.mesh["faces"])
        scene = build_scene(scene_config_of(rec), mesh_mm=mesh)
        self.viewer = CellViewer(scene, rec.mesh["target_mm"], host, port, band_mm)
        self.band_mm = band_mm
        self.timeline = Timeline(rec)
        self._areas = mesh_vertex_areas(rec.mesh)
        tcp = rec.signals.get("tcp_m")
        draw_overlays(self.viewer.server, scene, rec.mesh, rec.gauge, tcp if tcp is not None and len(tcp) else None)
        self._rows_shown: int | None = None
        self._playing = threading.Event()
        self._stop = threading.Event()
        self._seek_lock = threading.Lock()
        self._build_gui()
        self.seek(0.0)
        self._thread = threading.Thread(target=self._play_loop, name="grindcell-replay", daemon=True)
        self._thread.start()

    def _build_gui(self) -> None:
        gui = self.viewer.server.gui
        end = self.timeline.end_s
        with gui.add_folder("Replay", order=2):
            self.slider = gui.add_slider(
                "time [s]",
                min=0.0,
                max=max(end, 1e-3),
                step=max(end / 2000, 1e-3),
                initial_value=0.0,
                disabled=end <= 0,
            )
            self.play_button = gui.add_button("Play", icon="player-play")
            self.pause_button = gui.add_button("Pause", icon="player-pause")
            self.speed = gui.add_dropdown("speed", SPEEDS, initial_value="20x")
            self.prev_button = gui.add_button("Previous pass", icon="player-track-prev")
            self.next_button = gui.add_button("Next pass", icon="player-track-next")
            self.pass_md = gui.add_markdown("")
        with gui.add_folder("Zones", order=3):
            self.zones_md = gui.add_markdown("")
        self.slider.on_update(lambda _: self.seek(self.slider.value))
        self.play_button.on_click(lambda _: self.play())
        self.pause_button.on_click(lambda _: self.pause())
        self.prev_button.on_click(lambda _: self.step(-1))
        self.next_button.on_click(lambda _: self.step(+1))

    @property
    def url(self) -> str:
        """The address to open in a browser on this machine."""
        return self.viewer.url

    def seek(self, time_s: float) -> None:
        """Show the episode at ``time_s`` [s]: arm pose, heatmap, pass and zone panel."""
        t = float(np.clip(time_s, 0.0, self.timeline.end_s))
        with self._seek_lock:
            k = self.timeline.signal_index(t)
            if k is not None and np.all(np.isfinite(self.rec.signals["q"][k])):
                self.viewer.arm.set_q(self.rec.signals["q"][k])
            rows = self.timeline.rows_done(t)
            if rows != self._rows_shown:
                self.viewer.set_thickness(self.rec.thickness_at(rows - 1))
                zones = zone_stats(self.rec, rows, self.band_mm, self._areas)
                surface = surface_stats(self.rec, rows, self.band_mm, self._areas)
                self.zones_md.content = zone_table_markdown(zones, surface)
                self._rows_shown = rows
            row = self.timeline.row_at(t)
            running = row >= 0 and self.timeline.starts_s[row] <= t < self.timeline.ends_s[row]
            self.pass_md.content = pass_markdown(self.rec, row, t, running)

    def step(self, direction: int) -> None:
        """Jump to the next (+1) or previous (-1) pass end."""
        now = float(self.slider.value)
        t = self.timeline.next_pass_end(now) if direction > 0 else self.timeline.previous_pass_end(now)
        self.pause()
        self.slider.value = t

    def play(self) -> None:
        """Advance the timeline at the chosen speed until paused or at the end."""
        if self.slider.value >= self.timeline.end_s:
            self.slider.value = 0.0
        self._playing.set()

    def pause(self) -> None:
        """Stop advancing the timeline."""
        self._playing.clear()

    def _play_loop(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(PLAY_PERIOD_S):
            now = time.monotonic()
            if self._playing.is_set():
                t = float(self.slider.value) + (now - last) * float(self.speed.value.rstrip("x"))
                if t >= self.timeline.end_s:
                    t = self.timeline.end_s
                    self._playing.clear()
                self.slider.value = t
            last = now

    def close(self) -> None:
        """Stop playing and stop the server."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.viewer.close()
