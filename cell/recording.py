"""Episode recordings: one HDF5 file per episode, written atomically, read back with checks.

Layout (format ``grindcell-episode``, version 1):
    /            attrs: format, version, seed, config (JSON), code_version, created, complete
                 (false when Ctrl-C or SIGTERM stopped the episode), stopped (what stopped it),
                 catalogue (JSON: the regions' coating and sandpaper entries as ground)
    /mesh        vertices_mm (V, 3) float32, faces (F, 3) int32, zone (V,) int32,
                 target_mm (V,) float32 (NaN outside coated regions)
    /thickness   initial_mm (V,) float32; after_pass_mm (P, V) float32, one row per pass
    /passes      table of the P passes: zone, pass_index, force_n, spindle_rpm, feed_mm_s,
                 measured_before_mm, measured_after_mm, removed_mm, time_s, duration_s,
                 paper_usage_s, paper_capability, sandpaper_changes
    /signals     time series decimated to ``signal_rate_hz``: time_s, q (N, 6), force_command_n,
                 force_measured_n, contact_force_n, spindle_rad_s, tcp_m (N, 3), pass_row
    /gauge       vertex (G,) int32, zone (G,) int32
    /events      JSON lines (kind, time_s, zone, message)

Optional in version 1 (readers fall back when a file lacks them):
    /mesh        region (V,) int32 (index into the root attr region_names, -1 outside),
                 uv_mm (V, 2) float32 (2-D surface coordinates for the maps [mm]),
                 raster_segments_mm (S, 2, 3) (cell.viewer.overlays)
    /            attrs: region_names (JSON list), zone{N}_region, summary (JSON: the episode's
                 whole-surface and gauge figures, cell.summary.surface_summary)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from models.errors import RecordingError
from models.outputs import atomic_write

FORMAT = "grindcell-episode"
VERSION = 1
PASS_FIELDS = (
    "zone",
    "pass_index",
    "force_n",
    "spindle_rpm",
    "feed_mm_s",
    "measured_before_mm",
    "measured_after_mm",
    "removed_mm",
    "time_s",
    "duration_s",
    "paper_usage_s",
    "paper_capability",
    "sandpaper_changes",
)
SIGNAL_FIELDS = (
    "time_s",
    "q",
    "force_command_n",
    "force_measured_n",
    "contact_force_n",
    "spindle_rad_s",
    "tcp_m",
    "pass_row",
)


@dataclass
class Recording:
    """An episode in memory; ``save`` writes it, ``load`` reads and checks one."""

    attrs: dict
    mesh: dict
    initial_mm: np.ndarray
    after_pass_mm: list = field(default_factory=list)
    passes: list = field(default_factory=list)
    signals: dict = field(default_factory=lambda: {k: [] for k in SIGNAL_FIELDS})
    gauge: dict = field(default_factory=dict)
    events: list = field(default_factory=list)

    def add_pass(self, row: dict, thickness_mm: np.ndarray) -> None:
        """Append one pass (all PASS_FIELDS) and the per-vertex thickness after it."""
        missing = [k for k in PASS_FIELDS if k not in row]
        if missing:
            raise RecordingError(f"pass row lacks field {missing[0]!r}")
        self.passes.append({k: float(row[k]) for k in PASS_FIELDS})
        self.after_pass_mm.append(np.asarray(thickness_mm, dtype=np.float32).copy())

    def add_signals(self, **columns) -> None:
        """Append decimated signal rows (every SIGNAL_FIELDS column, equal lengths)."""
        for k in SIGNAL_FIELDS:
            self.signals[k].append(np.asarray(columns[k]))

    def event(self, kind: str, time_s: float, zone: int, message: str) -> None:
        """Record an event (sandpaper change, substrate reached, refusal, ...)."""
        self.events.append({"kind": kind, "time_s": float(time_s), "zone": int(zone), "message": message})

    def save(self, path: str | Path) -> Path:
        """Write the recording atomically (temporary file in the same folder, then rename; models.outputs)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)

        def write(tmp: Path) -> None:
            with h5py.File(tmp, "w") as f:
                self._write(f)

        return atomic_write(path, write)

    def as_loaded(self) -> LoadedRecording:
        """The recording as ``load_recording`` would read it back, without writing it.

        Attributes that are not numbers or strings are JSON text, as in the file; the arrays
        are new ones (the per-pass rows and signal chunks joined), the mesh and gauge arrays
        are shared.
        """
        attrs = {"format": FORMAT, "version": VERSION}
        attrs.update({k: v if isinstance(v, int | float | str) else json.dumps(v) for k, v in self.attrs.items()})
        initial = np.asarray(self.initial_mm, dtype=np.float32)
        after = np.array(self.after_pass_mm, dtype=np.float32).reshape(-1, len(initial))
        passes = {k: np.array([r[k] for r in self.passes], dtype=float) for k in PASS_FIELDS}
        signals = {}
        for k in SIGNAL_FIELDS:
            parts = self.signals[k]
            empty = np.zeros((0, 6) if k == "q" else (0, 3) if k == "tcp_m" else 0)
            signals[k] = np.concatenate(parts) if parts else empty
        mesh = {k: np.asarray(v) for k, v in self.mesh.items()}
        gauge = {k: np.asarray(v) for k, v in self.gauge.items()}
        return LoadedRecording(attrs, mesh, initial, after, passes, signals, gauge, list(self.events))

    def _write(self, f: h5py.File) -> None:
        rec = self.as_loaded()
        f.attrs.update(rec.attrs)
        g = f.create_group("mesh")
        for k, v in rec.mesh.items():
            g.create_dataset(k, data=v, compression="gzip")
        t = f.create_group("thickness")
        n = len(rec.initial_mm)
        t.create_dataset("initial_mm", data=rec.initial_mm, compression="gzip")
        after = rec.after_pass_mm
        t.create_dataset("after_pass_mm", data=after, compression="gzip", chunks=(1, n) if len(after) else None)
        p = f.create_group("passes")
        for k in PASS_FIELDS:
            p.create_dataset(k, data=rec.passes[k])
        s = f.create_group("signals")
        for k in SIGNAL_FIELDS:
            s.create_dataset(k, data=rec.signals[k], compression="gzip")
        gg = f.create_group("gauge")
        for k, v in rec.gauge.items():
            gg.create_dataset(k, data=v)
        f.create_dataset("events", data=np.array([json.dumps(e) for e in rec.events], dtype=h5py.string_dtype()))


@dataclass(frozen=True)
class LoadedRecording:
    """A recording read back: plain arrays and dicts."""

    attrs: dict
    mesh: dict
    initial_mm: np.ndarray
    after_pass_mm: np.ndarray
    passes: dict
    signals: dict
    gauge: dict
    events: list

    def thickness_at(self, pass_row: int) -> np.ndarray:
        """Per-vertex thickness after pass row ``pass_row`` (-1: before any pass) [mm]."""
        return self.initial_mm if pass_row < 0 else self.after_pass_mm[pass_row]


def load_recording(path: str | Path) -> LoadedRecording:
    """Read and check a recording; RecordingError names what is missing, truncated or foreign."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"recording {str(path)!r} does not exist")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise RecordingError(f"recording {str(path)!r} is not a readable HDF5 file (truncated?): {exc}") from None
    with f:
        fmt, ver = f.attrs.get("format"), f.attrs.get("version")
        ver = ver.item() if hasattr(ver, "item") else ver
        if fmt != FORMAT:
            raise RecordingError(f"{str(path)!r} is not a grindcell episode recording (format {fmt!r})")
        if ver != VERSION:
            raise RecordingError(f"{str(path)!r} has recording version {ver!r}; this grindcell reads version {VERSION}")
        try:
            attrs = {k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()}
            mesh = {k: f["mesh"][k][()] for k in f["mesh"]}
            initial = f["thickness/initial_mm"][()]
            after = f["thickness/after_pass_mm"][()]
            passes = {k: f["passes"][k][()] for k in PASS_FIELDS}
            signals = {k: f["signals"][k][()] for k in SIGNAL_FIELDS}
            gauge = {k: f["gauge"][k][()] for k in f["gauge"]}
            events = [json.loads(e) for e in f["events"].asstr()[()]]
        except (KeyError, OSError) as exc:
            raise RecordingError(f"recording {str(path)!r} is incomplete or truncated: {exc}") from None
    if after.shape[1:] != initial.shape or len(after) != len(passes["zone"]):
        raise RecordingError(
            f"recording {str(path)!r} is inconsistent: {len(after)} thickness rows for {len(passes['zone'])} passes"
        )
    return LoadedRecording(attrs, mesh, initial, after, passes, signals, gauge, events)
