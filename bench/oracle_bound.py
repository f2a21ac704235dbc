"""What the zone MDP allows at best: a controller that knows each task's hidden truth.

The oracle is the model-based controller (policy.model_based) with its removal estimate
replaced, before every pass, by the simulator's true expected removal at the reference point:
the hidden removal factor and the paper's true capability (hidden wear factor included). What
it cannot know is what no controller can: each pass's random variation (pass CV), the
variation between gauge points, and the gauge's noise, and it acts on the same measured
means. It reads hidden task parameters, so it is a bound for reading figures, never a
decision maker: no observation of any learner changes.

Part 1 sweeps the aim inside the band, the per-pass over-grinding bound and the staging fraction
on the 5 test tasks and prints, for each setting, the issue's four figures (share of points
in band, share of zones over-ground, mean |d|, passes) and whether all four goals are met at
once (>= 99 %, <= 0.1 %, <= 23.4 um, <= 6). Part 2 is the ideal last pass: the zone mean
measured just above the band (in a window of ``w`` um) before a final pass aimed at 23.4 um,
with the truth known, so that only the gauge's noise of the measured mean and the pass's
variation remain; the zone over-grinds when its lowest gauge point lands below the target,
its lowest point below its mean by as much as in one of the oracle's own zones (resampled).
Usage: ``PYTHONPATH=. python bench/oracle_bound.py [--zones 400] [--seed 0]``; the last line
is one JSON object.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time

import numpy as np

from policy.env import default_config
from policy.evaluate import evaluate, run_zones, summary
from policy.model_based import ModelBasedConfig, ModelBasedController
from policy.tasks import test_tasks
from policy.train import zone_env_factory

GOALS = {"points_in_band": 0.99, "zones_overground": 0.001, "mean_abs_dev_mm": 0.0234, "passes": 6.0}


class OracleController(ModelBasedController):
    """Model-based controller whose removal estimate is the hidden truth (bound only)."""

    name = "oracle"

    def act(self, obs, info=None):
        """Set the estimate to the true expected removal at the reference point, then decide."""
        if self._env is not None:
            d = self._env.dyn
            ti = d.task_index
            cap = d.arr.capability(ti, d.usage, d.work, d.loaded)
            m_true = d.arr.k_nom[ti] * d.arr.k_factor[ti] * cap * self.ref_d[self.task_index]
            obs_arr = np.asarray(obs, dtype=float).reshape(self.n, 3)
            new = np.flatnonzero(np.isnan(self.x[:, 0]))
            if new.size:
                self._start_zone(new, obs_arr)
            self.x[:, 0] = np.log(m_true)
            self.C[:, 0, :] = 0.0
            self.C[:, :, 0] = 0.0
        return super().act(obs, info)


def ideal_last_pass(low_um: np.ndarray, aim_um: float, windows_um, cfg, n: int = 2_000_000, seed: int = 0) -> dict:
    """Over-ground share after an ideal last pass, per pre-final window [um] (Monte Carlo).

    Args:
        low_um: Lowest gauge point minus the zone's mean at the end, from real zones [um];
            resampled.
        aim_um: Aimed zone-mean deviation [um].
        windows_um: Widths of the window above the band in which the pre-final measured
            deviation lies, uniformly [um].
        cfg: Zone MDP config (gauge noise, points, pass CV, band).
        n: Zones drawn per window.
        seed: Seed of the draws.
    """
    rng = np.random.default_rng(seed)
    gauge_um = 1e3 * cfg.gauge_sigma_mm / np.sqrt(cfg.n_points)
    low = rng.choice(np.asarray(low_um, dtype=float), n)
    out = {}
    for w in windows_um:
        pre = 1e3 * cfg.band_mm + rng.uniform(0.0, w, n)
        mean = aim_um - rng.normal(0.0, gauge_um, n) - cfg.pass_cv * (pre - aim_um) * rng.standard_normal(n)
        out[f"{w:g}"] = float(np.mean(mean + low < 0.0))
    return out


def main(argv: list[str] | None = None) -> int:
    """Sweep the oracle's settings and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--zones", type=int, default=400, help="zones per test task")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    tasks = test_tasks()
    aims = (0.015, 0.018, 0.020, 0.023, 0.025, 0.030)
    p_overs = (0.0005, 0.002, 0.01)
    stages = (0.6, 0.85)
    rows, t0 = [], time.monotonic()
    settings = list(itertools.product(aims, p_overs, stages))
    for k, (aim, p_over, stage) in enumerate(settings):
        cfg = ModelBasedConfig(aim_mm=aim, p_over=p_over, stage_fraction=stage)
        res = summary(evaluate(OracleController(cfg), tasks, zones=args.zones, seed=args.seed, adapt_samples=0))
        met = {
            "points_in_band": res["points_in_band"] >= GOALS["points_in_band"],
            "zones_overground": res["zones_overground"] <= GOALS["zones_overground"],
            "mean_abs_dev_mm": res["mean_abs_dev_mm"] <= GOALS["mean_abs_dev_mm"],
            "passes": res["passes"] <= GOALS["passes"],
        }
        row = {"aim_mm": aim, "p_over": p_over, "stage_fraction": stage, **res, "all_goals": all(met.values())}
        rows.append(row)
        print(
            f"[{k + 1}/{len(settings)}] aim {aim * 1e3:4.1f} um p_over {p_over:<6g} stage {stage:4.2f}: "
            f"in band {res['points_in_band']:.2%}, over-ground {res['zones_overground']:.2%}, "
            f"|d| {res['mean_abs_dev_mm'] * 1e3:.1f} um, passes {res['passes']:.2f}"
            f"{'  ALL GOALS' if row['all_goals'] else ''}  ({time.monotonic() - t0:.0f} s)",
            flush=True,
        )
    best = min(rows, key=lambda r: r["zones_overground"])
    env_cfg = default_config()
    within, low = [], []
    for i, task in enumerate(tasks):  # the oracle's own end-of-zone point spread at the 23 um aim
        cfg = ModelBasedConfig(aim_mm=0.023, p_over=best["p_over"], stage_fraction=best["stage_fraction"])
        zones = run_zones(OracleController(cfg), zone_env_factory()([task], args.zones, args.seed * 1000 + 2 * i + 1))
        dev = np.array([z["point_deviation_mm"] for z in zones]) * 1e3
        within += list(dev.std(axis=1))
        low += list(dev.min(axis=1) - dev.mean(axis=1))
    within_sd = float(np.sqrt(np.mean(np.square(within))))
    windows = (0.0, 5.0, 10.0, 20.0)
    ideal = ideal_last_pass(np.array(low), 1e3 * GOALS["mean_abs_dev_mm"], windows, env_cfg, seed=args.seed)
    print(
        f"end of zone (oracle, 23 um aim): points about the zone mean {within_sd:.2f} um rms, "
        f"lowest point {-np.mean(low):.2f} um below it on average"
    )
    for w, share in ideal.items():
        print(f"ideal last pass to 23.4 um from {50:g}-{50 + float(w):g} um: {share:.3%} of zones over-ground")
    feasible = [r for r in rows if r["all_goals"]]
    low_over = [r for r in rows if r["zones_overground"] <= GOALS["zones_overground"]]
    best_band = max(rows, key=lambda r: r["points_in_band"])
    out = {
        "zones_per_task": args.zones,
        "settings": len(rows),
        "settings_meeting_all_goals": len(feasible),
        "best_points_in_band": round(best_band["points_in_band"], 5),
        "best_points_in_band_setting": {k: best_band[k] for k in ("aim_mm", "p_over", "stage_fraction")},
        "min_mean_abs_dev_mm_with_overground_le_0p1pct": (
            round(min(r["mean_abs_dev_mm"] for r in low_over), 5) if low_over else None
        ),
        "min_overground_share": round(best["zones_overground"], 5),
        "min_overground_setting": {k: best[k] for k in ("aim_mm", "p_over", "stage_fraction", "mean_abs_dev_mm")},
        "end_of_zone_point_spread_um": round(within_sd, 3),
        "end_of_zone_lowest_point_below_mean_um": round(-float(np.mean(low)), 3),
        "ideal_last_pass_overground_share_by_window_um": {k: round(v, 6) for k, v in ideal.items()},
        "wall_s": round(time.monotonic() - t0, 1),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
