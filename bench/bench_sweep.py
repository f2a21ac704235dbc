"""The same small CPU-bound sweep in process, on 1 local Ray worker and on 2: wall times and Ray's overheads.

Each job adapts and evaluates the model-based controller on the five test tasks of its seed,
``--zones`` fresh zones in all (policy.evaluate: the zone MDP, numpy; a few seconds of one
core), so that every job does the same work. Every mode
runs the same jobs into a fresh folder: in process through ``policy.sweep.run_sweep`` with
``--workers 1``, on Ray through the sweep's own local Ray (``connect``, ``run_on_ray``) with
1 and 2 CPUs; a mode's wall time includes starting and stopping Ray. ``jobs_wall_s`` is the
time from submitting the jobs to the last result (workers' imports included), the part two
workers can share; start-up and shutdown are given beside it. The goal: 2 workers at least
1.7x faster than 1 on a 2-core machine. Run it on an idle machine: other load takes the
second core.

    PYTHONPATH=. python bench/bench_sweep.py [--jobs 16] [--zones 15000]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from policy.sweep import Job, SweepOptions, run_sweep


def evaluate_job(folder: Path, zones: int, seed: int) -> dict:
    """The model-based evaluation of the five test tasks of ``seed`` (the sweep's unit of CPU work).

    Every job does the same work (all five tasks, ``zones`` zones in all), so the two workers'
    shares are even and the bench measures the scaling, not how the jobs happen to split.
    """
    from policy.evaluate import evaluate
    from policy.model_based import ModelBasedController
    from policy.tasks import test_tasks

    rows = evaluate(ModelBasedController(), test_tasks(seed), zones=max(1, zones // 5), seed=seed)
    return {"points_in_band": [r.points_in_band for r in rows], "mean_abs_dev_mm": [r.mean_abs_dev_mm for r in rows]}


def _fresh(run) -> dict:
    root = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    try:
        return run(root)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def in_process(jobs: list[Job]) -> dict:
    """The sweep with ``--workers 1``: in this process, without Ray."""

    def run(root: Path) -> dict:
        t0 = time.perf_counter()
        done = run_sweep(jobs, root, SweepOptions(workers=1), progress=False, desc="bench in process")
        metrics = {k: r["metrics"] for k, r in done.records.items()}
        wall = time.perf_counter() - t0
        return {"wall_s": wall, "startup_s": 0.0, "jobs_wall_s": wall, "backend": done.backend, "metrics": metrics}

    return _fresh(run)


def on_local_ray(jobs: list[Job], workers: int) -> dict:
    """The sweep on a local Ray of ``workers`` CPUs, the embedded default's set-up (started and stopped here)."""
    from policy.sweep.ray_backend import connect, run_on_ray

    def run(root: Path) -> dict:
        t0 = time.perf_counter()
        ray, _, backend, startup = connect(None, workers)
        try:
            t1 = time.perf_counter()
            run_on_ray(ray, jobs, root, lambda job, brief: None)
            t2 = time.perf_counter()
        finally:
            ray.shutdown()
        wall = time.perf_counter() - t0
        metrics = {j.key: json.loads((root / j.key / "result.json").read_text())["metrics"] for j in jobs}
        out = {"wall_s": wall, "startup_s": startup, "jobs_wall_s": t2 - t1, "shutdown_s": time.perf_counter() - t2}
        return {**out, "backend": backend, "metrics": metrics}

    return _fresh(run)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=16, help="jobs in the sweep")
    parser.add_argument(
        "--zones", type=int, default=15000, help="zones per job, over the five test tasks (about 0.25 ms of CPU each)"
    )
    args = parser.parse_args()
    from policy.sweep.ray_backend import ray_available, usable_cpus

    if not ray_available():
        raise SystemExit("bench_sweep needs Ray: pip install -e '.[cluster]'")
    kwargs = [{"zones": args.zones, "seed": i} for i in range(args.jobs)]
    jobs = [Job(f"job{i}", evaluate_job, kw) for i, kw in enumerate(kwargs)]
    load = os.getloadavg()[0]
    modes = {"in_process": in_process(jobs), "ray1": on_local_ray(jobs, 1), "ray2": on_local_ray(jobs, 2)}
    same = len({json.dumps(m["metrics"], sort_keys=True) for m in modes.values()}) == 1
    out = {"jobs": args.jobs, "zones_per_job": args.zones, "cpus": usable_cpus(), "load_avg_1min_before": load}
    for name, m in modes.items():
        out[f"{name}_wall_s"] = round(m["wall_s"], 2)
        if name != "in_process":
            out[f"{name}_startup_s"] = round(m["startup_s"], 2)
            out[f"{name}_jobs_wall_s"] = round(m["jobs_wall_s"], 2)
            out[f"{name}_shutdown_s"] = round(m["shutdown_s"], 2)
    out["speedup_2_over_1_jobs_x"] = round(out["ray1_jobs_wall_s"] / out["ray2_jobs_wall_s"], 3)
    out["speedup_2_over_1_total_x"] = round(out["ray1_wall_s"] / out["ray2_wall_s"], 3)
    out["ray_overhead_per_job_s"] = round((out["ray1_jobs_wall_s"] - out["in_process_wall_s"]) / args.jobs, 3)
    out["same_results"] = same
    out["goal_speedup_x"] = 1.7
    out["load_avg_1min_after"] = os.getloadavg()[0]
    for name, m in modes.items():
        print(f"{name}: {m['wall_s']:.1f} s ({m['backend']}; Ray start-up {m['startup_s']:.1f} s)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
