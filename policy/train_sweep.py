"""``grindcell train ALGO --seeds A-B``: one training run per seed, as the jobs of a sweep.

Each seed's run folder is the one a single ``--seed N`` run uses (``runs/ALGO-seedN``, or
``OUT/seedN`` with ``--out OUT``), so a seed trained alone is not trained again, and a run
stopped part-way resumes from its checkpoint. The job's ``result.json`` beside the
checkpoint holds the run's last logged figures. A ``--catalogue`` file goes to every job by
its absolute path (and its SHA-256, so that an edited file trains again); a task file's own
``catalogue`` is read by each job from the task file.
"""

from __future__ import annotations

import csv
from pathlib import Path

from policy.run_catalogue import file_record, job_catalogue
from policy.sweep import Job, SweepOptions, run_sweep
from policy.tasks import resolve_task_set


def train_job(
    folder: Path,
    algo: str,
    config,
    seed: int,
    tasks: str,
    checkpoint_every: int,
    catalogue: str | None = None,
    catalogue_sha256: str = "",
) -> dict:
    """Sweep job: train ``algo`` with ``config`` and ``seed`` in ``folder`` (resuming its checkpoint).

    ``catalogue`` is a user catalogue file in place of the task file's (``--catalogue``), None for none.

    Returns:
        The checkpoint's path, iterations, transitions and the last row of logged figures.
    """
    import torch

    from policy.train import train

    torch.set_num_threads(1)
    task_set = resolve_task_set(tasks, seed, job_catalogue(catalogue, catalogue_sha256))
    run = train(
        algo,
        config,
        folder,
        seed=seed,
        tasks=task_set.tasks,
        checkpoint_every=checkpoint_every,
        progress=False,
        catalogue=task_set.catalogue,
    )
    with open(folder / "charts.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    last = {k: float(v) for k, v in (rows[-1] if rows else {}).items() if v not in ("", None)}
    ret = last.get("episode_return")
    return {
        "checkpoint": str(run.checkpoint),
        "iterations": run.iterations,
        "transitions": int(getattr(run.learner, "num_timesteps", 0)),
        "charts": last,
        "line": f"{run.iterations} iterations" + (f", episode return {ret:.3g}" if ret is not None else ""),
    }


def seed_folders(algo: str, seeds: tuple[int, ...], out: str | None) -> tuple[Path, dict[int, str]]:
    """The sweep's root and each seed's run folder relative to it."""
    if out is None:
        return Path("runs"), {s: f"{algo}-seed{s}" for s in seeds}
    return Path(out), {s: f"seed{s}" for s in seeds}


def train_seeds(
    algo: str,
    config,
    seeds: tuple[int, ...],
    tasks: str,
    out: str | None,
    checkpoint_every: int,
    sweep: SweepOptions | None = None,
    progress: bool = True,
    catalogue: str | None = None,
) -> list[Path]:
    """Train ``algo`` once per seed, fanned out as ``sweep`` says.

    Args:
        algo: Learner name (policy.train.ALGORITHMS).
        config: Its config dataclass (the same for every seed).
        seeds: The seeds.
        tasks: ``train``, ``test`` or a task TOML file (resolved per seed).
        out: Parent of the ``seedN`` run folders; ``runs/ALGO-seedN`` each if None.
        checkpoint_every: Iterations between checkpoints.
        sweep: Where the runs go; a local Ray sized to the machine if None.
        progress: Show the bar over the runs.
        catalogue: User catalogue file in place of the task file's, or None.

    Returns:
        The checkpoints, in seed order (only the finished ones when ``sweep.max_jobs`` left some).
    """
    root, keys = seed_folders(algo, seeds, out)
    task_spec = str(Path(tasks).resolve()) if Path(tasks).suffix == ".toml" else tasks
    common = {"algo": algo, "config": config, "tasks": task_spec, "checkpoint_every": checkpoint_every}
    if catalogue is not None:  # only then, so that the specs of sweeps without one stay as they were
        record = file_record(catalogue)
        common.update(catalogue=record["file"], catalogue_sha256=record["sha256"])
    jobs = [Job(keys[s], train_job, {**common, "seed": s}, f"{algo} seed {s}") for s in seeds]
    done = run_sweep(jobs, root, sweep, progress=progress, desc=f"train {algo}")
    return [Path(done.records[j.key]["metrics"]["checkpoint"]) for j in jobs if j.key in done.records]


__all__ = ["seed_folders", "train_job", "train_seeds"]
