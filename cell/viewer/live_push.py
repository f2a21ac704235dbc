"""The live view's push process: a CellViewer drawing the frames LiveViewer hands over."""

from __future__ import annotations

import signal
from typing import NamedTuple

import numpy as np

from cell.scene import CellScene
from cell.viewer.server import CellViewer
from models.errors import ConfigError, GrindcellError
from models.surface import vertex_areas


class Frame(NamedTuple):
    """One state to show, sent through the frame pipe; the thickness travels in shared memory."""

    thickness: bool
    """Whether a new thickness field is in the shared buffer."""
    q: tuple | None
    """The six arm joint angles [rad], or None to keep the pose."""
    status: str
    """Markdown of the Live panel (time, process parameters, sandpaper state)."""


class Pusher:
    """The viewer of the push process with its Live and Zones panels.

    Args:
        scene: The cell scene of the episode.
        target_mm: Target residual per vertex [mm], (V,); NaN where uncoated.
        zone: Zone label per vertex, (V,), for the per-zone panel; None hides it.
        host: Interface to bind.
        port: Port to listen on.
        band_mm: Width of the tolerance band [mm].
    """

    def __init__(self, scene: CellScene, target_mm, zone, host: str, port: int, band_mm: float) -> None:
        self.viewer = CellViewer(scene, target_mm, host, port, band_mm)
        self._zones = None if zone is None else self._zone_index(zone)
        gui = self.viewer.server.gui
        with gui.add_folder("Live", order=2):
            self.status_md = gui.add_markdown("waiting for the episode")
        with gui.add_folder("Zones", order=3):
            self.zones_md = gui.add_markdown("")
        self._shown_q: tuple | None = None

    def push(self, thickness_mm: np.ndarray | None, frame: Frame) -> bool:
        """Show one frame: the arm (if it moved), the heatmap tiles that changed, the panels.

        Returns:
            Whether a panel's text changed.
        """
        v = self.viewer
        changed = False
        with v.server.atomic():  # one wake-up of viser's event loop per frame
            if frame.q is not None and frame.q != self._shown_q:
                v.arm.set_q(frame.q)
                self._shown_q = frame.q
            if thickness_mm is not None and v.set_thickness(thickness_mm) and self._zones is not None:
                self.zones_md.content = self._zone_table(v.thickness_mm)
                changed = True
            if frame.status != self.status_md.content:
                self.status_md.content = frame.status
                changed = True
        return changed

    def _zone_index(self, zone) -> tuple:
        """Coated vertices with a zone, their zone labels, each one's label index and area, zone areas."""
        z = np.asarray(zone)
        if z.shape != self.viewer.target_mm.shape:
            raise ConfigError(f"zone has shape {z.shape}; expected {self.viewer.target_mm.shape}")
        mask = (z >= 0) & np.isfinite(self.viewer.target_mm)
        labels, inv = np.unique(z[mask], return_inverse=True)
        w = vertex_areas(self.viewer.scene.mesh_mm)[mask]  # each vertex weighs the area it represents
        return mask, labels, inv, w, np.maximum(np.bincount(inv, w, len(labels)), 1e-12)

    def _zone_table(self, thickness: np.ndarray) -> str:
        mask, labels, inv, w, area = self._zones
        d = thickness[mask] - self.viewer.target_mm[mask]
        mean_abs = np.bincount(inv, w * np.abs(d), len(labels)) / area
        in_band = np.bincount(inv, w * ((d >= 0) & (d <= self.viewer.band_mm)), len(labels)) / area
        below = np.bincount(inv, w * (d < 0), len(labels)) / area
        rows = ["| zone | mean abs dev [um] | area in band | area below target |", "|---|---|---|---|"]
        for lab, m, b, o in zip(labels, mean_abs, in_band, below):
            rows.append(f"| {lab} | {1e3 * m:.1f} | {100 * b:.0f} % | {f'**{100 * o:.0f} %**' if o > 0 else '0 %'} |")
        return "live, over the whole area of each zone (true thickness):\n\n" + "\n".join(rows)


def _send_error(replies, exc: BaseException) -> None:
    try:
        replies.send(("error", exc))
    except Exception:  # an exception that does not pickle still arrives as its text
        replies.send(("error", GrindcellError(f"{type(exc).__name__}: {exc}")))


def serve(scene, target_mm, zone, host, port, band_mm, frames, replies, shared, free, pushes) -> None:
    """Main function of the push process: serve the viewer and show each frame that arrives.

    Replies are ``("ready", url, port)`` once the server listens, ``("shown", status, zones)``
    after a push that changed a panel's text, and ``("error", exception)`` before it stops.
    It copies the thickness out of ``shared`` and releases ``free`` before it pushes, so the
    simulation's process can write the next field while this one draws. It stops on a None
    frame or when the frame pipe closes (the simulation's process is gone); Ctrl-C is left
    to that process, which closes the view.

    Args:
        scene, target_mm, zone, host, port, band_mm: As for Pusher.
        frames: Receiving end of the frame pipe (Frame or None).
        replies: Sending end of the reply pipe.
        shared: Shared float64 buffer of the thickness field [mm], (V,).
        free: Semaphore released when ``shared`` may be written again.
        pushes: Shared counter of the frames pushed.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        pusher = Pusher(scene, target_mm, zone, host, port, band_mm)
    except Exception as exc:
        _send_error(replies, exc)
        return
    try:
        replies.send(("ready", pusher.viewer.url, pusher.viewer.server.get_port()))
        thickness = np.frombuffer(shared, dtype=float)
        mine = np.empty_like(thickness)
        while (frame := frames.recv()) is not None:
            if frame.thickness:
                np.copyto(mine, thickness)
            free.release()
            if pusher.push(mine if frame.thickness else None, frame):
                replies.send(("shown", pusher.status_md.content, pusher.zones_md.content))
            pushes.value += 1
    except EOFError:
        pass
    except Exception as exc:
        _send_error(replies, exc)
    finally:
        pusher.viewer.close()
