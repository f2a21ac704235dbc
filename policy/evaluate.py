"""Evaluation of a decision maker on tasks after few-shot adaptation: per-task zone metrics.

Per task: the decision maker (a copy, so tasks do not leak into each other) adapts on its own
env from at most ``adapt_samples`` transitions, then grinds ``zones`` fresh zones, one per
env of an evaluation env with another seed; each env's first zone counts, so short zones are
not over-represented. Metrics use the simulated true thickness at every gauge point:
d = residual - target [mm], in band when 0 <= d <= band.
"""

from __future__ import annotations

import copy
import csv
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from models.outputs import atomic_write
from policy.env import default_config, learner_env_config, zone_env_factory

METRICS = (
    "points_in_band",
    "zones_overground",
    "mean_abs_dev_mm",
    "aim_spread_mm",
    "passes",
    "grinding_time_s",
    "zones",
)


@dataclass
class TaskMetrics:
    """Results on one task."""

    task: str
    points_in_band: float
    """Share of gauge points with 0 <= d <= band [-]."""
    zones_overground: float
    """Share of zones with any point below target [-]."""
    mean_abs_dev_mm: float
    """Mean |residual - target| over points [mm]."""
    aim_spread_mm: float
    """RMS of zone-mean d about the controller's aim (about their mean if it has none) [mm]."""
    aim_mm: float
    """The aim used for the spread [mm]."""
    passes: float
    """Mean passes per zone."""
    grinding_time_s: float
    """Mean contact time per zone [s]."""
    zones: int
    """Zones evaluated."""


def run_zones(dm, env, max_steps: int = 1000) -> list[dict]:
    """Grind until every env of ``env`` has finished its first zone; return those zones' metrics."""
    if hasattr(dm, "bind"):
        dm.bind(env)
    obs = np.asarray(env.reset())
    n = obs.shape[0]
    first: list[dict | None] = [None] * n
    for _ in range(max_steps):
        a = dm.act(obs)
        obs, _, term, trunc, info = env.step(a)
        dm.observe(a, obs, term, trunc, info)
        ep = info.get("episode")
        if ep is not None:
            for j, i in enumerate(np.asarray(ep["env"])):
                if first[i] is None:
                    first[i] = {k: v[j] for k, v in ep.items()}
        if all(f is not None for f in first):
            break
    return [f for f in first if f is not None]


def zone_metrics(task: str, zones: list[dict], band_mm: float, aim_mm: float | None) -> TaskMetrics:
    """Aggregate end-of-zone records into ``TaskMetrics``."""
    dev = np.concatenate([np.atleast_1d(z["point_deviation_mm"]) for z in zones])
    means = np.array([np.mean(z["point_deviation_mm"]) for z in zones])
    aim = float(np.mean(means)) if aim_mm is None else float(aim_mm)
    return TaskMetrics(
        task=task,
        points_in_band=float(np.mean((dev >= 0) & (dev <= band_mm))),
        zones_overground=float(np.mean([bool(z["overground"]) for z in zones])),
        mean_abs_dev_mm=float(np.mean(np.abs(dev))),
        aim_spread_mm=float(np.sqrt(np.mean((means - aim) ** 2))),
        aim_mm=aim,
        passes=float(np.mean([z["passes"] for z in zones])),
        grinding_time_s=float(np.mean([z["grinding_time_s"] for z in zones])),
        zones=len(zones),
    )


def evaluate(
    dm,
    tasks: Sequence,
    zones: int = 100,
    seed: int = 0,
    env_factory=None,
    adapt_samples: int = 50,
    adapt_steps: int | None = None,
    catalogue=None,
    stop_guard_mm: float | None = None,
) -> list[TaskMetrics]:
    """Adapt a copy of ``dm`` to each task and measure it on ``zones`` fresh zones.

    Args:
        dm: A DecisionMaker (policy.decision).
        tasks: Tasks to evaluate on.
        zones: Zones per task.
        seed: Seed of the adaptation and evaluation envs.
        env_factory: (tasks, num_envs, seed) -> batched env; if None, the zone MDP a learner
            was trained on (its state and reward; policy.train.learner_env_config), else the
            default zone MDP.
        adapt_samples: Transition budget of the adaptation (0: no adaptation).
        adapt_steps: Gradient steps of the adaptation (learner default if None).
        catalogue: Catalogue of the tasks' coatings and grits for the default env factory
            (policy.tasks.TaskSet.catalogue); the shipped one when None. A given
            ``env_factory`` brings its own.
        stop_guard_mm: Guard of the stop rule (models.stop_rule) for the default env factory,
            in place of the MDP's (0 by default; 0.01 is the cell's); None keeps it.

    Returns:
        One ``TaskMetrics`` per task.
    """
    if env_factory is None:
        cfg = getattr(dm, "cfg", None)
        if hasattr(cfg, "reward"):  # a learner adapts on the MDP it was trained on
            env_config, obs = learner_env_config(cfg), None
        else:
            env_config, obs = default_config(), getattr(cfg, "obs", None)
        if stop_guard_mm is not None:
            env_config = replace(env_config, stop_guard_mm=stop_guard_mm)
        env_factory = zone_env_factory(env_config, obs=obs, catalogue=catalogue)
    out = []
    for i, task in enumerate(tasks):
        local = copy.deepcopy(dm)
        if adapt_samples > 0:
            local.adapt(env_factory([task], 10, seed * 1000 + 2 * i), adapt_samples, adapt_steps)
        env = env_factory([task], zones, seed * 1000 + 2 * i + 1)
        band = getattr(getattr(env, "config", None), "band_mm", 0.05)
        out.append(
            zone_metrics(getattr(task, "name", str(task)), run_zones(local, env), band, getattr(local, "aim_mm", None))
        )
    return out


def summary(rows: Sequence[TaskMetrics]) -> dict[str, float]:
    """Zone-weighted means of the metrics over tasks."""
    w = np.array([r.zones for r in rows], dtype=float)
    return {k: float(np.average([getattr(r, k) for r in rows], weights=w)) for k in METRICS if k != "zones"}


def format_table(rows: Sequence[TaskMetrics]) -> str:
    """A plain-text table of the per-task metrics and their zone-weighted mean."""
    head = f"{'task':34s} {'in band':>8s} {'over':>7s} {'|d| mm':>8s} {'spread':>8s} {'passes':>7s} {'time s':>7s}"
    lines = [head]
    for r in rows:
        lines.append(
            f"{r.task:34s} {r.points_in_band:8.2%} {r.zones_overground:7.2%} "
            f"{r.mean_abs_dev_mm:8.4f} {r.aim_spread_mm:8.4f} {r.passes:7.2f} {r.grinding_time_s:7.1f}"
        )
    s = summary(rows)
    lines.append(
        f"{'mean':34s} {s['points_in_band']:8.2%} {s['zones_overground']:7.2%} "
        f"{s['mean_abs_dev_mm']:8.4f} {s['aim_spread_mm']:8.4f} {s['passes']:7.2f} {s['grinding_time_s']:7.1f}"
    )
    return "\n".join(lines)


def write_metrics(rows: Sequence[TaskMetrics], out_dir: str | Path, info: dict | None = None) -> Path:
    """Write ``metrics.csv`` and ``metrics.json`` (per task and summary) to ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def write_csv(path: Path) -> None:
        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(asdict(rows[0])))
            w.writeheader()
            for r in rows:
                w.writerow(asdict(r))

    atomic_write(out / "metrics.csv", write_csv)
    data = {"info": info or {}, "tasks": [asdict(r) for r in rows], "summary": summary(rows)}
    return atomic_write(out / "metrics.json", lambda p: p.write_text(json.dumps(data, indent=2)))
