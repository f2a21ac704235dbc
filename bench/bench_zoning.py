"""How far position-resolved feed lets zones grow: zones, paper changes, passes and time per zoning.

Run from the repository root:  python bench/bench_zoning.py [CONFIG] [--seed N] [--ratios 1.3 2 4]
First counts, on the part's first gauge readings, the zones the paper's zoning would need (zones
of near-equal allowance, spread at most half the band, models.zoning.removal_zones: the only
zoning a uniform feed can finish) and how many of them are narrower than the footprint. Then
grinds the same part (same seed) in the MuJoCo cell with the feed varied along the lines at
each zone ratio given (``zone_max_ratio``: larger ratios, fewer and wider zones), and with a
uniform feed at the smallest ratio, and prints zones, passes, paper changes, grinding time and
the area figures of each run. Ends with one JSON line; keys carry their units.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from cell.episode import Episode
from cell.episode_config import load_episode_config
from cell.recording import load_recording
from controllers.raster import RasterConfig, line_spacing_mm
from models.footprint import contact_footprint
from models.gauge import measure
from models.process import BAND_MM, FORCE_RANGE_N
from models.zoning import CoatedRegion, removal_zones


def paper_zones(episode: Episode, seed: int) -> dict:
    """Zones of the paper's equal-allowance zoning on the part's first readings, and how many are too narrow."""
    rng = np.random.default_rng(seed)
    field, width = episode.field, contact_footprint(FORCE_RANGE_N[0]).width_mm
    total = narrow = 0
    for rp in episode.plan.regions:
        r = rp.spec
        v = field.vertices_mm
        lo, hi = v[rp.vertices].min(axis=0), v[rp.vertices].max(axis=0)
        region = CoatedRegion(r.name, r.coating, r.target_mm, r.grit, r.thickness_mm, (tuple(lo), tuple(hi)))
        measured = measure(field.thickness_mm, rng, episode.cfg.gauge_sigma_mm)  # read at the zoning's grid
        zones = removal_zones(v, region, rp.vertices, measured, 0.5 * BAND_MM, grid_mm=episode.cfg.gauge_grid_mm)
        total += len(zones)
        for z in zones:
            uv = episode.plan.uv_mm[z.vertices]
            narrow += int(min(np.ptp(uv[:, 0]), np.ptp(uv[:, 1])) < width)
    return {"paper_zones": total, "paper_zones_narrower_than_footprint": narrow, "footprint_width_mm": width}


def run(config, seed: int, ratio: float, feed_mode: str, out: Path) -> dict:
    """One episode at a zone ratio and feed mode; its figures."""
    cfg = load_episode_config(config, seed=seed, zone_max_ratio=ratio, feed_mode=feed_mode, out_dir=str(out))
    t0 = time.perf_counter()
    result = Episode(cfg, progress=True).run()
    summary = json.loads(result.summary_json.read_text())
    rec = load_recording(result.recording)
    return {
        "zone_max_ratio": ratio,
        "feed_mode": feed_mode,
        "zones": summary["zones"],
        "passes": summary["passes"],
        "paper_changes": int(rec.passes["sandpaper_changes"].sum()),
        "grinding_time_s": float(rec.passes["duration_s"].sum()),
        "area_in_band": summary["area_in_band"],
        "area_below_target": summary["area_below_target"],
        "gauge_points_in_band": summary["gauge_points_in_band"],
        "zones_overground": summary["zones_overground"],
        "wall_s": round(time.perf_counter() - t0, 1),
        "summary": str(result.summary_json),
    }


def main() -> None:
    """Run the zonings and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=None, help="episode TOML (default: the shipped default)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    parser.add_argument("--ratios", type=float, nargs="+", default=[1.3, 2.0, 4.0], help="zone_max_ratio values")
    parser.add_argument("--out", default="runs/bench_zoning", help="output folder of the episodes")
    args = parser.parse_args()
    base = load_episode_config(args.config, seed=args.seed)
    paper = paper_zones(Episode(base, progress=False), args.seed)
    spread_um, spacing = 1e3 * 0.5 * BAND_MM, line_spacing_mm(RasterConfig())
    print(
        f"the paper's zoning (allowance spread <= {spread_um:.0f} um) would need {paper['paper_zones']} zones, "
        f"{paper['paper_zones_narrower_than_footprint']} of them narrower than the "
        f"{paper['footprint_width_mm']:.0f} mm footprint; raster line spacing {spacing:.1f} mm"
    )
    runs = [("uniform", min(args.ratios))] + [("resolved", r) for r in args.ratios]
    rows = [run(args.config, args.seed, r, mode, Path(args.out) / f"{mode}-{r:g}") for mode, r in runs]
    print("| feed | zone ratio | zones | passes | paper changes | grinding time [s] | area in band | below target |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        cells = (
            row["feed_mode"],
            f"{row['zone_max_ratio']:g}",
            row["zones"],
            row["passes"],
            row["paper_changes"],
            f"{row['grinding_time_s']:.0f}",
            f"{100 * row['area_in_band']:.1f} %",
            f"{100 * row['area_below_target']:.2f} %",
        )
        print("| " + " | ".join(str(c) for c in cells) + " |")
    print(json.dumps({"seed": args.seed, **paper, "runs": rows}))


if __name__ == "__main__":
    main()
