"""Run a sweep's jobs: skip the finished ones, run the rest in process or on Ray, show progress, collect results.

Where the jobs run (``SweepOptions``): ``workers=1`` runs them one after another in this
process, without Ray; ``address`` joins a running Ray cluster; otherwise (the default) a
local Ray is started and sized to the machine when Ray is installed and more than one job is
left, else the jobs run in process. A bar counts the jobs and each job prints one line when
it ends; on Ray the bar also names the jobs running now, with the share done of those that
write a progress note (training runs do: ``policy.sweep.job.ProgressNote``). The results
are read back from the jobs' ``result.json`` files, one per job key, so a job that ran twice
(a retry after its node died) is counted once. A sweep stopped by Ctrl-C, SIGTERM or a failed
job keeps every finished job; the same call resumes from them.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm.auto import tqdm

from models.errors import ConfigError, GrindcellError, Interrupted, SweepError
from models.outputs import prepare_out_dir
from policy.sweep.job import (
    PROGRESS_EVERY_S,
    RESULT_NAME,
    Job,
    check_key,
    execute,
    read_result,
    running_line,
    spec_of,
    spec_sha256,
)
from policy.sweep.ray_backend import connect, ray_available, run_on_ray


@dataclass(frozen=True)
class SweepOptions:
    """Where a sweep's jobs run."""

    workers: int | None = None
    """Parallel jobs: 1 in process without Ray; None: the usable cores (a local Ray)."""
    address: str | None = None
    """HOST:PORT of a running Ray cluster to join instead of starting a local Ray."""
    max_jobs: int | None = None
    """Run at most this many unfinished jobs, then return (a sweep in parts); None: all."""
    retries: int = 3
    """Retries of a job whose worker or node died (Ray only)."""


@dataclass
class SweepResult:
    """What a sweep left: the finished jobs' results and how this call ran."""

    records: dict[str, dict]
    """Result of every finished job by key, in the jobs' order (each key once)."""
    ran: list[str] = field(default_factory=list)
    """Keys of the jobs this call ran."""
    reused: list[str] = field(default_factory=list)
    """Keys of the jobs finished before this call."""
    missing: list[str] = field(default_factory=list)
    """Keys still unfinished (``max_jobs``)."""
    backend: str = "in process"
    """Where this call ran its jobs."""
    startup_s: float = 0.0
    """Time to start or join Ray [s] (0 in process)."""
    wall_s: float = 0.0
    """Wall time of this call [s]."""

    @property
    def complete(self) -> bool:
        """Whether every job has its result."""
        return not self.missing

    def metrics(self, key: str) -> dict:
        """A finished job's metrics."""
        return self.records[key]["metrics"]


def _check_jobs(jobs: Sequence[Job]) -> None:
    seen: set[str] = set()
    for job in jobs:
        check_key(job.key)
        if job.key in seen:
            raise ConfigError(f"two jobs of one sweep share the key {job.key!r}")
        seen.add(job.key)


def _backend(options: SweepOptions, pending: int) -> str:
    """``"ray"`` or ``"process"`` for ``pending`` jobs (SweepError where Ray is asked for but missing)."""
    if options.address is None and (options.workers == 1 or pending <= 1):
        return "process"
    if not ray_available():
        if options.address is not None or (options.workers or 1) > 1:
            raise SweepError(
                "Ray is not installed, so --workers above 1 and --address cannot be used; "
                'install it with `pip install -e ".[cluster]"` or run with --workers 1'
            )
        return "process"
    return "ray"


def _in_process(job: Job, root: Path) -> dict:
    """``execute`` in this process; a job's GrindcellError becomes a SweepError that names the job."""
    try:
        return execute(job, str(root))
    except (Interrupted, SweepError):
        raise
    except GrindcellError as exc:
        raise SweepError(f"job {job.name} failed: {exc}") from exc


def run_sweep(
    jobs: Sequence[Job],
    root: str | Path,
    options: SweepOptions | None = None,
    progress: bool = True,
    desc: str = "sweep",
) -> SweepResult:
    """Run every unfinished job of ``jobs`` under ``root`` and return all finished results.

    Args:
        jobs: The sweep's jobs (unique keys).
        root: Folder holding one folder per job (on a file system every worker sees).
        options: Where to run them; the defaults if None.
        progress: Show the bar over the jobs (the per-job lines are printed either way).
        desc: Name of the sweep in the bar and the lines.

    Returns:
        The results and how this call ran.

    Raises:
        Interrupted: Ctrl-C or SIGTERM; every job finished so far is kept.
        SweepError: A job failed or Ray could not be used; finished jobs are kept.
    """
    options = options or SweepOptions()
    _check_jobs(jobs)
    root = prepare_out_dir(Path(root).resolve(), f"{desc} folder")
    t0 = time.perf_counter()
    shas = {job.key: spec_sha256(spec_of(job)) for job in jobs}
    finished = {job.key for job in jobs if read_result(root / job.key, shas[job.key]) is not None}
    todo = [job for job in jobs if job.key not in finished]
    if options.max_jobs is not None:
        todo = todo[: options.max_jobs]
    result = SweepResult({}, reused=[j.key for j in jobs if j.key in finished])
    kind = _backend(options, len(todo)) if todo else "process"
    ray = started = None
    if kind == "ray":
        ray, started, result.backend, result.startup_s = connect(options.address, options.workers)
    print(
        f"{desc}: {len(jobs)} jobs, {len(finished)} finished earlier, {len(todo)} to run"
        + (f" on {result.backend} (started in {result.startup_s:.1f} s)" if todo and kind == "ray" else "")
        + (" in process" if todo and kind == "process" else ""),
        flush=True,
    )
    bar = tqdm(total=len(jobs), initial=len(finished), desc=desc, disable=not progress, unit="job")
    pending, since, looked = {job.key: job for job in todo}, time.time(), -1e9

    def tick() -> None:
        nonlocal looked
        if time.monotonic() - looked >= PROGRESS_EVERY_S:
            looked = time.monotonic()
            bar.set_postfix_str(running_line(root, pending.values(), since))

    def done(job: Job, brief: dict) -> None:
        result.ran.append(job.key)
        pending.pop(job.key, None)
        bar.update(1)
        where = f" on {brief['host']}" + (f" node {brief['node'][:8]}" if brief.get("node") else "")
        again = f", attempt {brief['attempt']}" if (brief.get("attempt") or 1) > 1 else ""
        line = f"; {brief['line']}" if brief.get("line") else ""
        tqdm.write(f"{desc}: {job.name} done in {brief['wall_s']:.1f} s{where}{again}{line}")

    try:
        if kind == "ray":
            run_on_ray(ray, todo, root, done, options.retries, tick if progress else None)
        else:
            for job in todo:
                done(job, _in_process(job, root))
    except (KeyboardInterrupt, Interrupted) as exc:
        why = exc.args[0] if isinstance(exc, KeyboardInterrupt) and exc.args else "Ctrl-C or SIGTERM"
        kept = [root / k / RESULT_NAME for k in (*result.reused, *result.ran)]
        n = len(kept)
        raise Interrupted(
            f"{desc} stopped by {why if isinstance(exc, KeyboardInterrupt) else exc}: {n} of {len(jobs)} jobs "
            "finished and kept; the same command resumes from them",
            kept=[*kept, *getattr(exc, "kept", ())],
        ) from None
    finally:
        bar.close()
        if started:
            ray.shutdown()
    for job in jobs:
        record = read_result(root / job.key, shas[job.key])
        if record is None:
            result.missing.append(job.key)
        else:
            result.records[job.key] = record
    result.wall_s = time.perf_counter() - t0
    return result


__all__ = ["SweepOptions", "SweepResult", "run_sweep"]
