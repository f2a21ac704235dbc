"""Uniform against position-resolved feed: the same part ground both ways, evenness per zone.

Run from the repository root:  python bench/bench_feed.py [CONFIG] [--seed N] [--out DIR]
Grinds one episode config (the shipped default unless given) twice on the same seed, in the
MuJoCo cell: once with every raster line at the decision maker's feed (``feed_mode = "uniform"``,
the paper's approach) and once with the feed varied along the lines so that each pass removes
the measured excess map (``feed_mode = "resolved"``). Same part, same zones, same decision
maker. For each zone it prints the std of the final residual - target over the zone's
vertices, and the area figures of both runs; the goal is a std at least 2x smaller with the
position-resolved feed. Ends with one JSON line; keys carry their units.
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


def _zone_std_um(recording: Path) -> dict[int, float]:
    rec = load_recording(recording)
    final = rec.after_pass_mm[-1] if len(rec.after_pass_mm) else rec.initial_mm
    dev = final - rec.mesh["target_mm"]
    zone = rec.mesh["zone"]
    return {int(z): float(1e3 * dev[zone == z].std()) for z in np.unique(zone[zone >= 0])}


def main() -> None:
    """Run both episodes and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=None, help="episode TOML (default: the shipped default)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    parser.add_argument("--out", default="runs/bench_feed", help="output folder of the two episodes")
    args = parser.parse_args()
    results = {}
    for mode in ("uniform", "resolved"):
        cfg = load_episode_config(args.config, seed=args.seed, feed_mode=mode, out_dir=str(Path(args.out) / mode))
        t0 = time.perf_counter()
        result = Episode(cfg, progress=True).run()
        summary = json.loads(result.summary_json.read_text())
        results[mode] = {
            "std_um": _zone_std_um(result.recording),
            "summary": summary,
            "wall_s": time.perf_counter() - t0,
        }
        print(f"{mode}: recording {result.recording}, summary {result.summary_json}")
    print("| zone | std uniform [um] | std resolved [um] | ratio |\n|---|---|---|---|")
    ratios = []
    for z, u in results["uniform"]["std_um"].items():
        r = results["resolved"]["std_um"][z]
        ratios.append(u / r)
        print(f"| {z} | {u:.1f} | {r:.1f} | {u / r:.1f} |")
    for mode, res in results.items():
        s = res["summary"]
        print(
            f"{mode}: {100 * s['area_in_band']:.1f} % of the area in band, {100 * s['area_below_target']:.2f} % "
            f"below target, {100 * s['gauge_points_in_band']:.1f} % of gauge points in band, "
            f"{s['zones_overground']} of {s['zones']} zones over-ground, {s['passes']} passes, {res['wall_s']:.0f} s"
        )
    line = {
        "seed": args.seed,
        "zone_std_uniform_um": [round(v, 2) for v in results["uniform"]["std_um"].values()],
        "zone_std_resolved_um": [round(v, 2) for v in results["resolved"]["std_um"].values()],
        "min_std_ratio": round(min(ratios), 2),
        "mean_std_ratio": round(float(np.mean(ratios)), 2),
        "area_in_band_uniform": results["uniform"]["summary"]["area_in_band"],
        "area_in_band_resolved": results["resolved"]["summary"]["area_in_band"],
        "wall_uniform_s": round(results["uniform"]["wall_s"], 1),
        "wall_resolved_s": round(results["resolved"]["wall_s"], 1),
    }
    print(json.dumps(line))


if __name__ == "__main__":
    main()
