"""How the gauge's density and its interpolation change an episode's result.

Run from the repository root:  python bench/bench_gauge_density.py [CONFIG] [--seed N]
    [--grids 10 20 30] [--interpolations kriging rbf]
Grinds the same part (same seed: same coat, same hidden factors) in the MuJoCo cell once per
gauge grid spacing and interpolation, and prints per run the gauge points, the passes, the
gauging time the points cost, and the whole-surface figures (area in band, below target,
above band, worst point below target) beside the gauge's own. A coarser grid reads fewer points
and sees less of the coat between them; a finer one costs gauging time. Ends with one JSON
line; keys carry their units.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from cell.episode import Episode
from cell.episode_config import load_episode_config
from models.gauge_map import INTERPOLATIONS


def run(config, seed: int, grid_mm: float, method: str, out: Path) -> dict:
    """One episode at a gauge grid and interpolation; its figures."""
    cfg = load_episode_config(config, seed=seed, gauge_grid_mm=grid_mm, gauge_interpolation=method, out_dir=str(out))
    t0 = time.perf_counter()
    result = Episode(cfg, progress=True).run()
    summary = json.loads(result.summary_json.read_text())
    print(f"wrote {result.summary_json}")
    keys = ("area_in_band", "area_below_target", "area_above_band", "worst_below_target_mm", "gauge_points")
    keys += ("gauge_points_in_band", "zones", "zones_overground", "passes")
    return {
        "gauge_grid_mm": grid_mm,
        "interpolation": method,
        **{k: summary[k] for k in keys},
        "wall_s": round(time.perf_counter() - t0, 1),
        "summary": str(result.summary_json),
    }


def main() -> None:
    """Run the gauge settings and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=None, help="episode TOML (default: the shipped default)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed")
    parser.add_argument("--grids", type=float, nargs="+", default=[10.0, 20.0, 30.0], help="gauge grid spacings [mm]")
    parser.add_argument("--interpolations", nargs="+", default=["kriging"], choices=INTERPOLATIONS)
    parser.add_argument("--out", default="runs/bench_gauge_density", help="output folder of the episodes")
    args = parser.parse_args()
    runs = [(g, m) for m in args.interpolations for g in args.grids]
    for g, m in runs:  # every setting is checked before the first episode runs
        load_episode_config(args.config, seed=args.seed, gauge_grid_mm=g, gauge_interpolation=m)
    rows = [run(args.config, args.seed, g, m, Path(args.out) / f"{m}-{g:g}mm") for g, m in runs]
    print("| grid [mm] | interpolation | gauge points | passes | area in band | below target | above band |")
    print("|---|---|---|---|---|---|---|")
    for row in rows:
        cells = (
            f"{row['gauge_grid_mm']:g}",
            row["interpolation"],
            row["gauge_points"],
            row["passes"],
            f"{100 * row['area_in_band']:.2f} %",
            f"{100 * row['area_below_target']:.3f} %",
            f"{100 * row['area_above_band']:.3f} %",
        )
        print("| " + " | ".join(str(c) for c in cells) + " |")
    print(json.dumps({"seed": args.seed, "runs": rows}))


if __name__ == "__main__":
    main()
