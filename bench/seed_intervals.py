"""A learned decision maker against the model-based controller over training seeds, with 95 % intervals.

For each seed s, the checkpoint trained with ``--seed s`` and the model-based controller are
evaluated as ``grindcell evaluate DECISION --tasks T --seed s`` does (the test tasks' hidden
factors, the adaptation and the evaluation zones all follow s), both judged by the stop rule the
learner trained on (its ``stop_guard_mm``, models.stop_rule), and the per-seed summaries are
compared: the mean of each figure over the seeds with its 95 % percentile-bootstrap interval
(policy.stats, as the report does), and the same for the paired difference learned minus
model-based. The learned one is "no worse" in a figure when the interval of that difference
reaches the side of zero that favours it (in band: its upper bound >= 0; over-ground: its
lower bound <= 0).

Usage: ``PYTHONPATH=. python bench/seed_intervals.py RUN0/checkpoint.pt RUN1/... RUN2/... [--seeds 0 1 2]
[--tasks test] [--zones 200]``; the i-th checkpoint belongs to the i-th seed. The last line is
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from policy.decision import load_decision_maker
from policy.evaluate import evaluate, summary
from policy.stats import bootstrap_ci
from policy.tasks import resolve_tasks

FIGURES = ("points_in_band", "zones_overground", "mean_abs_dev_mm", "passes")


def main(argv: list[str] | None = None) -> int:
    """Evaluate, compare and print."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+", help="one checkpoint per seed, in seed order")
    ap.add_argument("--seeds", type=int, nargs="+", default=None, help="the checkpoints' seeds (default 0, 1, ...)")
    ap.add_argument("--tasks", default="test", help="'test', 'train', a shipped task set or a TOML file")
    ap.add_argument("--zones", type=int, default=200, help="zones per task")
    args = ap.parse_args(argv)
    seeds = args.seeds or list(range(len(args.checkpoints)))
    if len(seeds) != len(args.checkpoints):
        ap.error(f"{len(args.checkpoints)} checkpoints but {len(seeds)} seeds")
    t0 = time.monotonic()
    rows: dict[str, list[dict]] = {"learned": [], "model-based": []}
    for seed, ckpt in zip(seeds, args.checkpoints):
        tasks = resolve_tasks(args.tasks, seed)
        learned = load_decision_maker(ckpt)
        guard = learned.cfg.stop_guard_mm  # the stop rule the learner trained on judges both
        for name, dm in (("learned", learned), ("model-based", load_decision_maker("model-based"))):
            res = summary(evaluate(dm, tasks, zones=args.zones, seed=seed, stop_guard_mm=guard))
            rows[name].append(res)
            print(
                f"seed {seed} {name:11s}: in band {res['points_in_band']:.2%}, over-ground "
                f"{res['zones_overground']:.2%}, |d| {1e3 * res['mean_abs_dev_mm']:.1f} um, passes "
                f"{res['passes']:.2f}  ({time.monotonic() - t0:.0f} s)",
                flush=True,
            )
    out: dict = {"tasks": args.tasks, "zones_per_task": args.zones, "seeds": seeds}
    for fig in FIGURES:
        a = np.array([r[fig] for r in rows["learned"]])
        b = np.array([r[fig] for r in rows["model-based"]])
        out[fig] = {
            "learned": bootstrap_ci(a)._asdict(),
            "model_based": bootstrap_ci(b)._asdict(),
            "difference": bootstrap_ci(a - b)._asdict(),
        }
        d = out[fig]["difference"]
        print(
            f"{fig:17s} learned {bootstrap_ci(a).format('.5f')}  model-based {bootstrap_ci(b).format('.5f')}"
            f"  difference {bootstrap_ci(a - b).format('.5f')}"
        )
        if fig == "points_in_band":
            out["no_worse_in_band"] = bool(d["high"] >= 0.0)
        if fig == "zones_overground":
            out["no_worse_overground"] = bool(d["low"] <= 0.0)
    out["wall_s"] = round(time.monotonic() - t0, 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
