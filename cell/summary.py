"""Per-zone results of an episode: the summary table and the PNG plots a process engineer reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cell.recording import LoadedRecording
from models.process import BAND_MM


def zone_summary(rec: LoadedRecording, band_mm: float = BAND_MM) -> list[dict]:
    """One row per zone from the true thickness at its gauge points after its last pass.

    Returns:
        Rows with zone, region, gauge points, mean |d| [mm], share in band, over-ground (any
        point below target), passes, grinding time [s] and sandpaper changes.
    """
    final = rec.after_pass_mm[-1] if len(rec.after_pass_mm) else rec.initial_mm
    target = rec.mesh["target_mm"]
    rows = []
    for z in np.unique(rec.gauge["zone"]):
        pts = rec.gauge["vertex"][rec.gauge["zone"] == z]
        d = final[pts] - target[pts]
        mine = rec.passes["zone"] == z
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
                "passes": int(mine.sum()),
                "grinding_time_s": float(rec.passes["duration_s"][mine].sum()),
                "sandpaper_changes": int(rec.passes["sandpaper_changes"][mine].sum()),
            }
        )
    return rows


def format_summary(rows: list[dict]) -> str:
    """Markdown table of zone_summary rows plus the episode totals."""
    head = (
        "| zone | region | points | mean abs dev [um] | in band | over-ground | passes | grinding time [s] "
        "| paper changes |\n|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        over = "yes" if r["overground"] else "no"
        lines.append(
            f"| {r['zone']} | {r['region']} | {r['points']} | {1e3 * r['mean_abs_dev_mm']:.1f} "
            f"| {100 * r['in_band']:.1f} % | {over} | {r['passes']} | {r['grinding_time_s']:.0f} "
            f"| {r['sandpaper_changes']} |"
        )
    pts = np.array([r["points"] for r in rows])
    inb = np.array([r["in_band"] for r in rows])
    dev = np.array([r["mean_abs_dev_mm"] for r in rows])
    lines.append(
        f"\nall zones: {100 * (inb * pts).sum() / pts.sum():.1f} % of {pts.sum()} gauge points in band, "
        f"{sum(r['overground'] for r in rows)} of {len(rows)} zones over-ground, mean |d| "
        f"{1e3 * (dev * pts).sum() / pts.sum():.1f} um, {sum(r['passes'] for r in rows)} passes"
    )
    return "\n".join(lines)


def plot_deviations(rec: LoadedRecording, path: Path, band_mm: float = BAND_MM) -> Path:
    """Histogram of residual - target at the gauge points per zone, band shaded (paper Figs. 12-16)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    final = rec.after_pass_mm[-1] if len(rec.after_pass_mm) else rec.initial_mm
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


def plot_thickness_maps(rec: LoadedRecording, path: Path) -> Path:
    """Thickness before and residual - target after, over the coated vertices (unrolled)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = rec.mesh["vertices_mm"]
    coated = np.isfinite(rec.mesh["target_mm"])
    final = rec.after_pass_mm[-1] if len(rec.after_pass_mm) else rec.initial_mm
    arc = np.arctan2(v[:, 1], v[:, 2]) * np.linalg.norm(v[:, 1:], axis=1)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    a = axes[0].scatter(v[coated, 0], arc[coated], c=rec.initial_mm[coated], s=1, cmap="viridis")
    axes[0].set_title("thickness before [mm]")
    fig.colorbar(a, ax=axes[0])
    dev = final[coated] - rec.mesh["target_mm"][coated]
    b = axes[1].scatter(v[coated, 0], arc[coated], c=dev, s=1, cmap="RdBu", vmin=-0.1, vmax=0.15)
    axes[1].set_title("residual - target after [mm]")
    fig.colorbar(b, ax=axes[1])
    for ax in axes:
        ax.set_xlabel("axial [mm]")
    axes[0].set_ylabel("arc [mm]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
