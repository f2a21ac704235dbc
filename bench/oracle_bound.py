"""What the zone MDP allows at best: a controller that knows each task's hidden truth.

The oracle is the model-based controller (policy.model_based) with its removal estimate
replaced, before every pass, by the simulator's true expected removal at the reference point:
the hidden removal factor and the paper's true capability (hidden wear factor included). What
it cannot know is what no controller can: each pass's random variation (pass CV), the
variation between gauge points, and the gauge's noise, and it acts on the same observations
as every decision maker: by default the gauge's state (policy.zone_state: the zone mean and the
filtered lowest and highest points), with ``--obs paper`` the paper's (H, Ha, Ma) alone. It
reads hidden task parameters, so it is a bound for reading figures, never a decision maker.

The bench sweeps the oracle's settings (on the gauge's state: the per-pass over-grinding bound,
the highest landing a finishing pass may take and the staging fraction; on the paper's: the
aim instead of the landing) on the 5 test tasks and prints, for each setting, the share of
points in band, of zones over-ground, the mean |d| and the passes per zone, whether issue 14's
four goals are met at once (>= 99.5 %, <= 0.1 %, <= 23.4 um, <= 6 passes), and then the front:
the settings no other setting beats in all of in band, over-ground and mean |d|.
Usage: ``PYTHONPATH=. python bench/oracle_bound.py [--zones 400] [--seed 0] [--obs paper]
[--stop-guard-mm 0.01]`` (the cell's guard of the stop rule, models.stop_rule);
the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time

import numpy as np

from policy.env import default_config, zone_env_factory
from policy.evaluate import evaluate, summary
from policy.model_based import ModelBasedConfig, ModelBasedController
from policy.tasks import test_tasks

GOALS = {"points_in_band": 0.995, "zones_overground": 0.001, "mean_abs_dev_mm": 0.0234, "passes": 6.0}
"""Issue 14's goals on the 5 test tasks."""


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
            obs_arr = np.asarray(obs, dtype=float).reshape(self.n, -1)
            new = np.flatnonzero(np.isnan(self.x[:, 0]))
            if new.size:
                self._start_zone(new, obs_arr)
            self.x[:, 0] = np.log(m_true)
            self.C[:, 0, :] = 0.0
            self.C[:, :, 0] = 0.0
        return super().act(obs, info)


def meets(res: dict) -> dict[str, bool]:
    """Which of the goals a summary meets."""
    return {
        "points_in_band": res["points_in_band"] >= GOALS["points_in_band"],
        "zones_overground": res["zones_overground"] <= GOALS["zones_overground"],
        "mean_abs_dev_mm": res["mean_abs_dev_mm"] <= GOALS["mean_abs_dev_mm"],
        "passes": res["passes"] <= GOALS["passes"],
    }


def front(rows: list[dict]) -> list[dict]:
    """Settings no other one beats in in band (higher), over-ground and mean |d| (lower) at once."""

    def beats(a: dict, b: dict) -> bool:
        ge = (
            a["points_in_band"] >= b["points_in_band"]
            and a["zones_overground"] <= b["zones_overground"]
            and a["mean_abs_dev_mm"] <= b["mean_abs_dev_mm"]
        )
        gt = (
            a["points_in_band"] > b["points_in_band"]
            or a["zones_overground"] < b["zones_overground"]
            or a["mean_abs_dev_mm"] < b["mean_abs_dev_mm"]
        )
        return ge and gt

    return [r for r in rows if not any(beats(o, r) for o in rows if o is not r)]


def main(argv: list[str] | None = None) -> int:
    """Sweep the oracle's settings and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--zones", type=int, default=400, help="zones per test task")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--obs", default="gauge", choices=("gauge", "paper"), help="the state the oracle acts on")
    ap.add_argument(
        "--stop-guard-mm",
        type=float,
        default=0.0,
        help="guard of the stop rule (models.stop_rule): 0 the zone MDP's default, 0.01 the cell's",
    )
    args = ap.parse_args(argv)
    tasks = test_tasks()
    factory = zone_env_factory(default_config(obs=args.obs, stop_guard_mm=args.stop_guard_mm))
    p_overs = (0.0005, 0.001, 0.002, 0.005)
    stages = (0.6, 0.85)
    if args.obs == "gauge":
        landings = (0.016, 0.019, 0.022, 0.025)
        keys = ("p_over", "finish_max_mm", "stage_fraction")
    else:
        landings = (0.018, 0.023, 0.025, 0.030)
        keys = ("p_over", "aim_mm", "stage_fraction")
    settings = [dict(zip(keys, s)) for s in itertools.product(p_overs, landings, stages)]
    rows, t0 = [], time.monotonic()
    for k, setting in enumerate(settings):
        dm = OracleController(ModelBasedConfig(**setting))
        res = summary(evaluate(dm, tasks, zones=args.zones, seed=args.seed, env_factory=factory, adapt_samples=0))
        row = {**setting, **res, "all_goals": all(meets(res).values())}
        rows.append(row)
        text = ", ".join(f"{key} {setting[key]:g}" for key in keys)
        print(
            f"[{k + 1}/{len(settings)}] {text}: in band {res['points_in_band']:.2%}, "
            f"over-ground {res['zones_overground']:.2%}, |d| {res['mean_abs_dev_mm'] * 1e3:.1f} um, "
            f"passes {res['passes']:.2f}{'  ALL GOALS' if row['all_goals'] else ''}  ({time.monotonic() - t0:.0f} s)",
            flush=True,
        )
    best = front(rows)
    print("front (in band / over-ground / mean |d| / passes):")
    for r in sorted(best, key=lambda r: r["zones_overground"]):
        print(
            f"  {', '.join(f'{key} {r[key]:g}' for key in keys)}: {r['points_in_band']:.2%} / "
            f"{r['zones_overground']:.2%} / {r['mean_abs_dev_mm'] * 1e3:.1f} um / {r['passes']:.2f}"
        )
    fields = (*keys, "points_in_band", "zones_overground", "mean_abs_dev_mm", "passes", "all_goals")
    out = {
        "obs": args.obs,
        "stop_guard_mm": args.stop_guard_mm,
        "zones_per_task": args.zones,
        "settings": len(rows),
        "settings_meeting_all_goals": sum(r["all_goals"] for r in rows),
        "front": [{f: (round(r[f], 5) if isinstance(r[f], float) else r[f]) for f in fields} for r in best],
        "wall_s": round(time.monotonic() - t0, 1),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
