"""``grindcell episode --seeds A-B``: one episode per seed as the jobs of a sweep, then the table over the seeds.

Each seed's episode writes into its own ``<out>/seed<N>/`` (recording, summaries, plots), and
the sweep's ``result.json`` goes beside them, so a stopped sweep resumes from its finished
seeds. A job's spec holds the episode file's SHA-256 (and the checkpoint's, for a learned
decision maker, and the user catalogue's where there is one, which goes to the jobs by its
absolute path): an edited file re-runs every seed. The table over the seeds is read from
the ``summary.json`` files the episodes wrote (cell.seeds_summary).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from cell.episode_config import DEFAULT_EPISODE, load_episode_config
from cell.seeds_summary import SUMMARY_NAME, read_seed_summary, write_seeds_summary
from models.errors import ConfigError
from models.outputs import prepare_out_dir
from policy.decision import SHIELD_SUFFIX, load_decision_maker, resolve_decision, split_shield
from policy.sweep import Job, SweepOptions, run_sweep
from policy.sweep.job import file_sha256


def episode_job(
    folder: Path,
    config: str,
    config_sha256: str,
    decision: str,
    decision_sha256: str,
    seed: int,
    catalogue: str | None = None,
    catalogue_sha256: str = "",
) -> dict:
    """Sweep job: run the episode of ``config`` with ``seed``, writing into ``folder`` (its seed folder).

    ``catalogue`` is the episode's user catalogue file (absolute), None for the shipped one alone.

    Returns:
        The paths it wrote and its summary.json figures.
    """
    import torch

    from cell.episode import Episode

    torch.set_num_threads(1)
    given = {"catalogue": catalogue} if catalogue is not None else {}
    cfg = load_episode_config(config, seed=seed, decision=decision, out_dir=str(Path(folder).parent), **given)
    for kind, path, digest in (("episode", config, config_sha256), ("catalogue", catalogue, catalogue_sha256)):
        if path is not None and file_sha256(path) != digest:
            raise ConfigError(f"{kind} file {path!r} changed while the sweep ran; run the sweep again")
    result = Episode(cfg, progress=False).run()
    figures = read_seed_summary(folder)
    line = (
        f"{100 * (figures['area_in_band'] or 0):.1f} % of the area and "
        f"{100 * (figures['gauge_points_in_band'] or 0):.1f} % of gauge points in band, "
        f"{figures['zones_overground']:.0f} of {figures['zones']:.0f} zones over-ground"
    )
    return {"recording": str(result.recording), "summary": str(folder / SUMMARY_NAME), "figures": figures, "line": line}


def episode_jobs(
    config: str | None,
    seeds: tuple[int, ...],
    decision: str | None,
    out: str | None,
    job: Callable | None = None,
    catalogue: str | None = None,
) -> tuple[Path, list[Job]]:
    """Check the episode's inputs and the seeds' folders, and build one job per seed.

    Args:
        config: Episode TOML; the shipped default if None.
        seeds: The seeds.
        decision: Decision maker overriding the file's, or None.
        out: Output folder overriding the file's, or None.
        job: The job function; ``episode_job`` if None (tests give a stand-in for the sweep machinery).
        catalogue: User catalogue file overriding the file's, or None.

    Returns:
        (the output folder, the jobs).
    """
    path = str(Path(config or DEFAULT_EPISODE).resolve())
    given = {"decision": decision, "out_dir": out, "catalogue": catalogue}
    cfg = load_episode_config(path, seed=seeds[0], **{k: v for k, v in given.items() if v is not None})
    out_dir = prepare_out_dir(Path(cfg.out_dir).resolve(), "output folder")
    for s in seeds:
        prepare_out_dir(out_dir / f"seed{s}", "output folder")
    choice, digest = cfg.decision, ""
    if choice != "model-based":  # a checkpoint that does not load fails here, not in every job
        # a shipped name stands for its file (the jobs carry that file's digest); a path is made absolute
        base, shielded = split_shield(resolve_decision(choice))
        base = str(Path(base).resolve())
        choice = base + (SHIELD_SUFFIX if shielded else "")
        load_decision_maker(choice)
        digest = file_sha256(base)
    common = {"config": path, "config_sha256": file_sha256(path), "decision": choice, "decision_sha256": digest}
    if cfg.catalogue is not None:  # only then, so that the specs of sweeps without one stay as they were
        cat = str(Path(cfg.catalogue).resolve())
        common.update(catalogue=cat, catalogue_sha256=file_sha256(cat))
    fn = job or episode_job
    return out_dir, [Job(f"seed{s}", fn, {**common, "seed": s}, f"episode seed {s}") for s in seeds]


def episode_seeds(
    config: str | None,
    seeds: tuple[int, ...],
    decision: str | None = None,
    out: str | None = None,
    sweep: SweepOptions | None = None,
    progress: bool = True,
    job: Callable | None = None,
    catalogue: str | None = None,
) -> tuple[Path, Path, str] | None:
    """Run the episode once per seed, fanned out as ``sweep`` says, and write the table over the seeds.

    ``catalogue`` is a user catalogue file in place of the episode file's, or None.

    Returns:
        (table Markdown, table JSON, the Markdown text), or None while seeds are left (``sweep.max_jobs``).
    """
    out_dir, jobs = episode_jobs(config, seeds, decision, out, job, catalogue)
    done = run_sweep(jobs, out_dir, sweep, progress=progress, desc="episodes")
    if not done.complete:
        return None
    return write_seeds_summary(out_dir, seeds)


__all__ = ["episode_job", "episode_jobs", "episode_seeds"]
