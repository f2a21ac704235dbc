"""Where a replay stands at a time: the pass rows done, the signal sample, zone statistics."""

from __future__ import annotations

import numpy as np

from cell.area import AREA_KEYS, area_figures, mesh_vertex_areas, surface_figures
from cell.recording import LoadedRecording
from models.process import BAND_MM


class Timeline:
    """Maps replay time to the recording's pass rows and signal samples.

    A pass row starts at its ``time_s`` and ends ``duration_s`` later; its thickness row
    (``after_pass_mm``) holds from its end on, so the heatmap steps at pass ends.

    Args:
        rec: The loaded recording.
    """

    def __init__(self, rec: LoadedRecording) -> None:
        p = rec.passes
        self.starts_s = np.asarray(p["time_s"], dtype=float)
        self.ends_s = self.starts_s + np.asarray(p["duration_s"], dtype=float)
        self.signal_t_s = np.asarray(rec.signals["time_s"], dtype=float).ravel()
        ends = [0.0, *self.ends_s.tolist(), *self.signal_t_s[-1:].tolist()]
        self.end_s = float(max(ends))

    @property
    def n_passes(self) -> int:
        """Number of pass rows."""
        return len(self.ends_s)

    def rows_done(self, time_s: float) -> int:
        """Number of pass rows finished at ``time_s`` (their end <= time_s)."""
        return int(np.searchsorted(self.ends_s, time_s, side="right"))

    def row_at(self, time_s: float) -> int:
        """The pass row in progress at ``time_s``, else the last finished one, else -1."""
        running = np.flatnonzero((self.starts_s <= time_s) & (time_s < self.ends_s))
        return int(running[-1]) if len(running) else self.rows_done(time_s) - 1

    def signal_index(self, time_s: float) -> int | None:
        """Index of the last signal sample at or before ``time_s``; None without signals."""
        if len(self.signal_t_s) == 0:
            return None
        return max(int(np.searchsorted(self.signal_t_s, time_s, side="right")) - 1, 0)

    def next_pass_end(self, time_s: float) -> float:
        """End time of the first pass ending after ``time_s`` (the timeline end if none) [s]."""
        later = self.ends_s[self.ends_s > time_s + 1e-9]
        return float(later[0]) if len(later) else self.end_s

    def previous_pass_end(self, time_s: float) -> float:
        """End time of the last pass ending before ``time_s`` (0 if none) [s]."""
        earlier = self.ends_s[self.ends_s < time_s - 1e-9]
        return float(earlier[-1]) if len(earlier) else 0.0


def zone_stats(
    rec: LoadedRecording, rows_done: int, band_mm: float = BAND_MM, areas_mm2: np.ndarray | None = None
) -> list[dict]:
    """Per-zone statistics after the first ``rows_done`` pass rows: gauge points and zone area.

    With every row done this equals cell.summary.zone_summary (same definitions, true
    thickness at the gauge points and over the zone's vertices); with fewer it shows the
    episode as it stood then.

    Args:
        rec: The loaded recording.
        rows_done: Pass rows finished, 0 to P.
        band_mm: Width of the tolerance band [mm].
        areas_mm2: Area per vertex [mm^2], (V,) (cell.area.mesh_vertex_areas); None computes it.

    Returns:
        Rows with zone, points, mean_abs_dev_mm, in_band (share of gauge points),
        overground_points (share), overground (any point below target), passes (done so far)
        and the zone's area figures (cell.area.area_figures: area_in_band, area_below_target,
        area_above_band, worst_below_target_mm).
    """
    thickness = rec.thickness_at(rows_done - 1)
    target = rec.mesh["target_mm"]
    zones_done = np.asarray(rec.passes["zone"])[:rows_done]
    areas = mesh_vertex_areas(rec.mesh) if areas_mm2 is None else areas_mm2
    _, per_zone = surface_figures(rec, thickness, areas, band_mm)
    empty = area_figures(np.zeros(0), np.zeros(0), band_mm)
    rows = []
    gz = np.asarray(rec.gauge.get("zone", np.zeros(0, int)))
    gv = np.asarray(rec.gauge.get("vertex", np.zeros(0, int)))
    for z in np.unique(gz):
        pts = gv[gz == z]
        d = thickness[pts] - target[pts]
        area = per_zone.get(int(z), empty)
        rows.append(
            {
                "zone": int(z),
                "points": len(pts),
                "mean_abs_dev_mm": float(np.abs(d).mean()),
                "in_band": float(((d >= 0) & (d <= band_mm)).mean()),
                "overground_points": float((d < 0).mean()),
                "overground": bool((d < 0).any()),
                "passes": int((zones_done == z).sum()),
                **{k: area[k] for k in AREA_KEYS},
            }
        )
    return rows


def surface_stats(rec: LoadedRecording, rows_done: int, band_mm: float = BAND_MM, areas_mm2=None) -> dict:
    """Area figures over every coated vertex after the first ``rows_done`` pass rows (cell.area)."""
    areas = mesh_vertex_areas(rec.mesh) if areas_mm2 is None else areas_mm2
    return surface_figures(rec, rec.thickness_at(rows_done - 1), areas, band_mm)[0]


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.0f}"


def area_cell(r: dict) -> str:
    """A row's area shares in band / below target / above band, in % (one compact table cell)."""
    return " / ".join(_pct(r.get(k)) for k in ("area_in_band", "area_below_target", "area_above_band"))


def zone_table_markdown(rows: list[dict], surface: dict | None = None) -> str:
    """Markdown table of zone_stats rows (mean |d| in um, shares in %), gauge and area side by side.

    Args:
        rows: zone_stats rows.
        surface: surface_stats of the same moment, for a whole-surface line under the table.
    """
    lines = [
        "| zone | mean abs dev [um] | in band | over-ground | passes | area in band / below / above [%] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        over = f"**yes** ({100 * r['overground_points']:.0f} %)" if r["overground"] else "no"
        lines.append(
            f"| {r['zone']} | {1e3 * r['mean_abs_dev_mm']:.1f} | {100 * r['in_band']:.0f} % | {over} | {r['passes']} "
            f"| {area_cell(r)} |"
        )
    if not rows:
        lines.append("| - | no gauge points recorded | | | | |")
    lines.insert(0, "at the gauge points, and over the zone's whole area:\n")
    if surface is not None and surface.get("area_in_band") is not None:
        lines.append(
            f"\n**whole coated surface** ({surface['area_mm2'] / 100:.0f} cm²): "
            f"{100 * surface['area_in_band']:.1f} % of the area in band, "
            f"{100 * surface['area_below_target']:.1f} % below target "
            f"(worst {1e3 * surface['worst_below_target_mm']:.1f} um), "
            f"{100 * surface['area_above_band']:.1f} % above band"
        )
    return "\n".join(lines)


def pass_markdown(rec: LoadedRecording, row: int, time_s: float, running: bool) -> str:
    """Process parameters and sandpaper state of pass row ``row`` as markdown."""
    if row < 0:
        return f"**t = {time_s:.1f} s** · no pass yet"
    p = {k: float(v[row]) for k, v in rec.passes.items()}
    state = "grinding" if running else "done"
    return (
        f"**t = {time_s:.1f} s** · pass row {row + 1}/{len(rec.passes['zone'])} ({state})  \n"
        f"zone {int(p['zone'])}, pass index {int(p['pass_index'])}  \n"
        f"F = {p['force_n']:.1f} N · Rs = {p['spindle_rpm']:.0f} rpm · Ms = {p['feed_mm_s']:.2f} mm/s  \n"
        f"measured {p['measured_before_mm']:.3f} → {p['measured_after_mm']:.3f} mm "
        f"(removed {1e3 * p['removed_mm']:.0f} um)  \n"
        f"sandpaper: usage {p['paper_usage_s']:.0f} s · capability {100 * p['paper_capability']:.0f} % · "
        f"changes {int(p['sandpaper_changes'])}"
    )
