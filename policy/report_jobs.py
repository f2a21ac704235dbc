"""The report as a sweep: one job per Table 7 decision maker x seed and per Table 5 learner x target x seed.

A job's folder is its training run's folder under the runs folder
(``t7-<steps>/<algo>/seed<N>``, ``t5-<steps>/<algo>/H<target>/seed<N>``): its checkpoint
beside its ``result.json``. A job's spec holds only the settings its result depends on
(``T5_SETTINGS`` or ``T7_SETTINGS``), so a report with more seeds reuses the finished
seeds' jobs, and a change of, say, the evaluation zones re-runs the Table 7 jobs (their
training is reused from the checkpoints) but not the Table 5 ones. A user catalogue goes to
every job by its absolute path and content digest (``catalogue``, ``catalogue_sha256``; only
when there is one, so that the specs of reports without one stay as they were); each job
refuses a file that changed since the report began.
"""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path

from models.errors import ConfigError
from models.outputs import atomic_write
from policy import report
from policy.run_catalogue import check_same_catalogue, job_catalogue
from policy.sweep import Job, SweepResult

T5_SETTINGS = ("t5_steps", "t5_test_zones", "quick")
"""ReportConfig fields a Table 5 job's result depends on (besides its learner, target and seed)."""
T7_SETTINGS = ("t7_steps", "zones", "adapt_samples", "adapt_curve_steps", "curve_zones", "gap_every", "quick")
"""ReportConfig fields a Table 7 job's result depends on (besides its decision maker and seed)."""
LAYOUT_SETTINGS = ("seeds", "t5_targets")
"""ReportConfig fields that say which jobs there are, not what one of them gives."""
RUNS_CATALOGUE_NAME = "catalogue.json"
"""In a report's runs folder: the user catalogue its jobs are made with (policy.run_catalogue's record)."""


def _config(settings: dict) -> report.ReportConfig:
    return report.ReportConfig(**settings)


def t5_job(
    folder: Path,
    settings: dict,
    algo: str,
    target: float,
    seed: int,
    runs: str,
    catalogue: str | None = None,
    catalogue_sha256: str = "",
) -> dict:
    """Sweep job: ``report.run_t5_cell`` in its run folder under ``runs``, with the user catalogue if any."""
    cat = job_catalogue(catalogue, catalogue_sha256)
    row = report.run_t5_cell(_config(settings), algo, target, seed, Path(runs), cat)
    return {**row, "line": f"final abs(d) {1e3 * row['final_deviation_mm']:.1f} um"}


def t7_job(
    folder: Path,
    settings: dict,
    algo: str,
    seed: int,
    runs: str,
    catalogue: str | None = None,
    catalogue_sha256: str = "",
) -> dict:
    """Sweep job: ``report.run_t7_cell`` in its run folder under ``runs``, with the user catalogue if any."""
    res = report.run_t7_cell(_config(settings), algo, seed, Path(runs), job_catalogue(catalogue, catalogue_sha256))
    s = res["summary"]
    line = f"{100 * s['points_in_band']:.1f} % in band, {100 * s['zones_overground']:.2f} % zones over-ground"
    return {**res, "line": line}


T7_ORDER = ("sac", "maml-ppo-be", "maml-vpg", "ppo-be", "ppo", "flc", "model-based")
"""Table 7's decision makers in the order the sweep submits their jobs: costliest first.

Longest processing time first: the jobs that take longest start first and short ones fill the
workers at the end, so that the sweep does not end on one long job while the other workers
idle. At the full budget on one core SAC takes about 2.2 h a seed (a gradient step per
transition), the on-policy learners 5-15 min, the FLC a minute and the model-based controller
a second; the Table 5 jobs, a few minutes each, come last.
"""


def report_jobs(cfg: report.ReportConfig, runs: Path, catalogue: dict | None = None) -> list[Job]:
    """The report's jobs: Table 7's first, costliest decision maker first (``T7_ORDER``), then Table 5's.

    Args:
        cfg: Budgets and sizes.
        runs: Folder of the jobs.
        catalogue: The user catalogue's record (policy.run_catalogue.file_record: absolute path and
            content digest), or None for the shipped catalogue alone.
    """
    conf = asdict(cfg)
    t5 = {k: conf[k] for k in T5_SETTINGS}
    t7 = {k: conf[k] for k in T7_SETTINGS}
    runs_text = str(Path(runs).resolve())
    common = {"runs": runs_text}
    if catalogue is not None:
        common.update(catalogue=catalogue["file"], catalogue_sha256=catalogue["sha256"])
    jobs = []
    for algo in T7_ORDER:
        for seed in range(cfg.seeds):
            key = f"t7-{cfg.t7_steps}/{algo}/seed{seed}"
            kwargs = {"settings": t7, "algo": algo, "seed": seed, **common}
            jobs.append(Job(key, t7_job, kwargs, f"Table 7 {report.LABELS[algo]} seed {seed}"))
    for seed in range(cfg.seeds):
        for target in cfg.t5_targets:
            for algo in report.T5_ALGOS:
                key = f"t5-{cfg.t5_steps}/{algo}/H{target:g}/seed{seed}"
                kwargs = {"settings": t5, "algo": algo, "target": target, "seed": seed, **common}
                jobs.append(Job(key, t5_job, kwargs, f"Table 5 {report.LABELS[algo]} H{target:g} seed {seed}"))
    return jobs


def check_runs_catalogue(runs: Path, catalogue: dict | None) -> None:
    """Refuse a runs folder whose jobs were made with another catalogue; record the catalogue in a new one.

    The jobs' run folders (and their checkpoints) do not depend on the catalogue, so a report
    resumed with another one would mix two catalogues' training in one report: the folder
    records its catalogue in ``RUNS_CATALOGUE_NAME`` before its first job. A folder that holds
    files but no record was made by a report before ``--catalogue``: the shipped catalogue.

    Args:
        runs: The report's runs folder (it exists).
        catalogue: The record of the catalogue asked for (policy.run_catalogue.file_record), None for none.

    Raises:
        CheckpointError: naming the record (or the folder), both catalogues and the two ways on.
    """
    path = Path(runs) / RUNS_CATALOGUE_NAME
    fix = "a new runs folder (--runs)"
    if path.is_file():
        try:
            saved = json.loads(path.read_text())["catalogue"]
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError(
                f"runs folder record {str(path)!r} is unreadable ({type(exc).__name__} {exc}); allowed: the JSON "
                f'object {{"catalogue": ...}} that `grindcell report` writes, or {fix}'
            ) from None
        check_same_catalogue(saved, catalogue, f"runs folder record {str(path)!r}", fix)
        return
    if any(Path(runs).iterdir()):
        where = f"runs folder {str(runs)!r} (no {RUNS_CATALOGUE_NAME}: made before reports recorded their catalogue)"
        check_same_catalogue(None, catalogue, where, fix)
    atomic_write(path, lambda p: p.write_text(json.dumps({"catalogue": catalogue}, indent=1)))


def _row(metrics: dict, attempt: int = 1) -> dict:
    """A job's metrics as its table row; a training budget without ``train_parts_timed`` (results
    made before parts were timed) gets it from the job's attempts: one attempt is all its parts."""
    row = {k: v for k, v in metrics.items() if k != "line"}
    budget = row.get("budget")
    if budget and budget.get("train_wall_s") is not None and "train_parts_timed" not in budget:
        row["budget"] = {**budget, "train_parts_timed": attempt == 1, "train_wall_s_here": budget["train_wall_s"]}
    return row


def assemble(cfg: report.ReportConfig, jobs: list[Job], done: SweepResult) -> tuple[list[dict], list[dict]]:
    """Per-seed Table 5 and Table 7 results (``run_table5`` / ``run_table7``'s shapes) from the jobs' results."""
    t5: list[dict] = [{a: {} for a in report.T5_ALGOS} for _ in range(cfg.seeds)]
    t7: list[dict] = [{} for _ in range(cfg.seeds)]
    for job in jobs:
        kw, row = job.kwargs, _row(done.metrics(job.key), done.records[job.key].get("attempt", 1))
        if job.fn is t7_job:
            t7[kw["seed"]][kw["algo"]] = row
        else:
            t5[kw["seed"]][kw["algo"]][f"{kw['target']:g}"] = row
    t5 = [{a: {f"{t:g}": s[a][f"{t:g}"] for t in cfg.t5_targets} for a in report.T5_ALGOS} for s in t5]
    t7 = [{a: s[a] for a in report.T7_ALGOS} for s in t7]
    return t5, t7


def job_times(jobs: list[Job], done: SweepResult) -> dict:
    """Wall time of the finished jobs [s], summed: all of them, and those this call ran.

    A job's own wall time is that of the attempt that finished it. A training run resumed from
    an attempt that was stopped keeps its earlier parts' training time in its checkpoint
    (``budget`` of report.budget_of): ``earlier_parts_s`` sums those, and ``untimed_jobs``
    counts the jobs that resumed from parts written before that time was kept (older results,
    or ones without the record that ran in more than one attempt), whose earlier parts are
    missing from the sums.
    """
    total = sum(done.records[j.key]["wall_s"] for j in jobs if j.key in done.records)
    now = sum(done.records[k]["wall_s"] for k in done.ran if k in done.records)
    earlier, untimed = 0.0, 0
    for j in jobs:
        if j.key not in done.records:
            continue
        budget = _row(done.metrics(j.key), done.records[j.key].get("attempt", 1)).get("budget") or {}
        if budget.get("train_wall_s") is None:  # no training (or a Table 5 job)
            continue
        if budget["train_parts_timed"]:
            earlier += max(0.0, budget["train_wall_s"] - budget["train_wall_s_here"])
        else:
            untimed += 1
    return {
        "jobs_wall_s": total,
        "jobs_wall_s_this_run": now,
        "jobs": len(jobs),
        "jobs_this_run": len(done.ran),
        "earlier_parts_s": earlier,
        "untimed_jobs": untimed,
    }


def check_settings_classified() -> list[str]:
    """ReportConfig fields in none of T5_SETTINGS, T7_SETTINGS and LAYOUT_SETTINGS (must be empty)."""
    known = set(T5_SETTINGS) | set(T7_SETTINGS) | set(LAYOUT_SETTINGS)
    return [f.name for f in fields(report.ReportConfig) if f.name not in known]


__all__ = ["RUNS_CATALOGUE_NAME", "assemble", "check_runs_catalogue", "job_times", "report_jobs", "t5_job", "t7_job"]
