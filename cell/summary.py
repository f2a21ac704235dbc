"""Per-zone results of an episode: the summary table and the PNG plots a process engineer reads.

The gauge figures are read at the gauge points, the area figures over every vertex of the
coated regions (cell.area), both from the simulated true thickness after the last pass; the
whole-surface summary (summary.json) is cell.surface_summary, the maps cell.maps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cell.area import AREA_KEYS, area_figures, final_thickness, mesh_vertex_areas, surface_figures
from cell.maps import plot_thickness_maps
from cell.recording import LoadedRecording
from models.process import BAND_MM


def zone_summary(rec: LoadedRecording, band_mm: float = BAND_MM, areas_mm2: np.ndarray | None = None) -> list[dict]:
    """One row per gauged zone: gauge figures at its points, area figures over its vertices.

    Args:
        rec: The loaded recording.
        band_mm: Width of the tolerance band [mm].
        areas_mm2: Area per vertex [mm^2], (V,); None computes it from the mesh.

    Returns:
        Rows with zone, region, gauge points, mean |d| [mm], share in band, over-ground (any
        point below target), passes, grinding time [s], sandpaper changes, and the zone's
        area figures (cell.area.area_figures: area_in_band, area_below_target, ...,
        mean_dev_area_mm and std_dev_area_mm over its vertices).
    """
    final = final_thickness(rec)
    target = rec.mesh["target_mm"]
    areas = mesh_vertex_areas(rec.mesh) if areas_mm2 is None else areas_mm2
    _, per_zone = surface_figures(rec, final, areas, band_mm)
    held = {int(e["zone"]) for e in rec.events if e["kind"] == "held"}
    rows = []
    for z in np.unique(rec.gauge["zone"]):
        pts = rec.gauge["vertex"][rec.gauge["zone"] == z]
        d = final[pts] - target[pts]
        mine = rec.passes["zone"] == z
        area = per_zone.get(int(z)) or area_figures(np.zeros(0), np.zeros(0), band_mm)
        rows.append(
            {
                "zone": int(z),
                "region": str(rec.attrs.get(f"zone{int(z)}_region", "")),
                "points": len(pts),
                "mean_abs_dev_mm": float(np.abs(d).mean()),
                "mean_dev_mm": float(d.mean()),
                "in_band": float(((d >= 0) & (d <= band_mm)).mean()),
                "overground_points": float((d < 0).mean()),
                "overground": bool((d < 0).any()),
                "held": int(z) in held,
                "passes": int(mine.sum()),
                "grinding_time_s": float(rec.passes["duration_s"][mine].sum()),
                "sandpaper_changes": int(rec.passes["sandpaper_changes"][mine].sum()),
                **{k: area[k] for k in AREA_KEYS},
                "area_mm2": area["area_mm2"],
                "mean_dev_area_mm": area["mean_dev_mm"],
                "std_dev_area_mm": area["std_dev_mm"],
            }
        )
    return rows


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f} %"


def format_summary(rows: list[dict], surface: dict | None = None) -> str:
    """Markdown tables of zone_summary rows (gauge and area figures) plus the episode totals.

    Args:
        rows: zone_summary rows.
        surface: The surface_summary, for the per-region table and the whole-surface line.
    """
    lines = [
        "| zone | region | points | mean abs dev [um] | in band (points) | in band (area) | below target (area) "
        "| above band (area) | worst below [um] | area mean ± std [um] | over-ground | passes "
        "| grinding time [s] | paper changes |",
        "|---" * 14 + "|",
    ]
    for r in rows:
        over = ("yes" if r["overground"] else "no") + (" (held)" if r["held"] else "")
        spread = (
            "-"
            if r.get("mean_dev_area_mm") is None
            else (f"{1e3 * r['mean_dev_area_mm']:+.1f} ± {1e3 * r['std_dev_area_mm']:.1f}")
        )
        lines.append(
            f"| {r['zone']} | {r['region']} | {r['points']} | {1e3 * r['mean_abs_dev_mm']:.1f} "
            f"| {_pct(r['in_band'])} | {_pct(r.get('area_in_band'))} | {_pct(r.get('area_below_target'))} "
            f"| {_pct(r.get('area_above_band'))} | {1e3 * r.get('worst_below_target_mm', 0.0):.1f} | {spread} "
            f"| {over} | {r['passes']} | {r['grinding_time_s']:.0f} | {r['sandpaper_changes']} |"
        )
    pts = np.array([r["points"] for r in rows])
    inb = np.array([r["in_band"] for r in rows])
    dev = np.array([r["mean_abs_dev_mm"] for r in rows])
    lines.append(
        f"\nall zones: {100 * (inb * pts).sum() / pts.sum():.1f} % of {pts.sum()} gauge points in band, "
        f"{sum(r['overground'] for r in rows)} of {len(rows)} zones over-ground, "
        f"{sum(r['held'] for r in rows)} held, mean |d| "
        f"{1e3 * (dev * pts).sum() / pts.sum():.1f} um, {sum(r['passes'] for r in rows)} passes"
    )
    if surface is not None:
        lines += _surface_lines(surface)
    return "\n".join(lines)


def _surface_lines(s: dict) -> list[str]:
    """The per-region table and the whole-surface line of format_summary."""
    lines = [
        "",
        "| region | area [cm²] | in band (area) | below target (area) | above band (area) | worst below [um] "
        "| area mean ± std [um] | in band (points) | zones | over-ground zones |",
        "|---" * 10 + "|",
    ]
    for r in s["regions"]:
        spread = "-" if r["mean_dev_mm"] is None else f"{1e3 * r['mean_dev_mm']:+.1f} ± {1e3 * r['std_dev_mm']:.1f}"
        lines.append(
            f"| {r['region']} | {r['area_mm2'] / 100:.1f} | {_pct(r['area_in_band'])} "
            f"| {_pct(r['area_below_target'])} | {_pct(r['area_above_band'])} "
            f"| {1e3 * r['worst_below_target_mm']:.1f} | {spread} | {_pct(r['gauge_points_in_band'])} "
            f"| {r['zones']} | {r['zones_overground']} |"
        )
    wall = "" if s["wall_time_s"] is None else f", wall time {s['wall_time_s']:.0f} s"
    lines.append(
        f"\nwhole coated surface ({s['coated_area_mm2'] / 100:.1f} cm²): {_pct(s['area_in_band'])} of the area "
        f"in band, {_pct(s['area_below_target'])} below target (worst {1e3 * s['worst_below_target_mm']:.1f} um "
        f"below), {_pct(s['area_above_band'])} above band; {_pct(s['gauge_points_in_band'])} of "
        f"{s['gauge_points']} gauge points in band; {s['zones_overground']} of {s['zones']} zones over-ground; "
        f"{s['passes']} passes{wall}"
    )
    return lines


def plot_deviations(rec: LoadedRecording, path: Path, band_mm: float = BAND_MM) -> Path:
    """Histogram of residual - target at the gauge points per zone, band shaded (paper Figs. 12-16)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    final = final_thickness(rec)
    target = rec.mesh["target_mm"]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.axvspan(0.0, band_mm, color="tab:blue", alpha=0.12, label="band [0, 0.05] mm")
    bins = np.linspace(-0.05, 0.15, 41)
    for z in np.unique(rec.gauge["zone"]):
        pts = rec.gauge["vertex"][rec.gauge["zone"] == z]
        ax.hist(final[pts] - target[pts], bins=bins, histtype="step", label=f"zone {z}")
    ax.set_xlabel("residual - target [mm]")
    ax.set_ylabel("gauge points")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


__all__ = ["format_summary", "plot_deviations", "plot_thickness_maps", "zone_summary"]
