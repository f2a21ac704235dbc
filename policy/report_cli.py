"""``grindcell report``: run the comparison over seeds and write ``report.md`` with its PNG plots."""

from __future__ import annotations

import argparse
import json
import typing
from dataclasses import asdict, fields, replace
from functools import partial
from pathlib import Path

import torch

from models import args as cli
from models.errors import ConfigError, UsageError
from models.outputs import atomic_write, prepare_out_dir
from models.schema import check_config
from policy import report
from policy.checkpoint import code_version
from policy.cli import add_catalogue_argument
from policy.env import ZoneEnvConfig
from policy.fuzzy import rules_text
from policy.report_compare import default_dm_lines, table5_lines, table7_lines
from policy.report_jobs import assemble, check_runs_catalogue, job_times, report_jobs
from policy.report_write import budget_section, catalogue_lines, t5_section, t7_aggregate, t7_section
from policy.run_catalogue import file_record, job_catalogue
from policy.sweep import SweepOptions, add_sweep_arguments, run_sweep, sweep_options
from policy.zone_dynamics import start_rates_mm


def run_report(
    cfg: report.ReportConfig,
    out_dir: str | Path,
    command: str = "",
    progress: bool = True,
    runs_dir=None,
    sweep: SweepOptions | None = None,
    catalogue: str | Path | None = None,
) -> Path | None:
    """Run (or reuse) every job of the comparison, fanned out as ``sweep`` says, and write the report.

    Every job (policy.report_jobs) writes its checkpoint and its ``result.json`` into its run
    folder; a finished job is never run again, so a report that is stopped, or run in parts
    (``sweep.max_jobs``), goes on from its finished jobs when called again.

    Args:
        cfg: Budgets and sizes.
        out_dir: Folder for ``report.md``, the PNGs and ``results.json``.
        command: The command line that made the report (written into it).
        progress: Show a progress bar over the jobs.
        runs_dir: Folder of the jobs (checkpoints and results, reused when present); ``out_dir/runs`` if None.
        sweep: Where the jobs run; a local Ray sized to the machine (or in process) if None.
        catalogue: User catalogue file every job's envs read (policy.report: the shipped task
            sets with its values), or None. Recorded in the runs folder: a runs folder made with
            another catalogue is refused (CheckpointError naming both).

    Returns:
        The path of ``report.md``, or None when jobs are left (``sweep.max_jobs``).
    """
    check_config(cfg, "report")
    torch.set_num_threads(1)
    used = file_record(catalogue)  # a bad file fails here, before any folder is touched
    out = prepare_out_dir(out_dir, "report folder")
    runs = prepare_out_dir(runs_dir if runs_dir is not None else out / "runs", "runs folder")
    check_runs_catalogue(runs, used)
    version = code_version()  # of the code this process runs (the tree may change while it runs)
    jobs = report_jobs(cfg, runs, used)
    done = run_sweep(jobs, runs, sweep, progress=progress, desc="report")
    if not done.complete:
        print(f"report: {len(done.records)} of {len(jobs)} jobs finished; the same command runs the rest")
        return None
    t5, t7 = assemble(cfg, jobs, done)
    times = {**job_times(jobs, done), "backend": done.backend, "startup_s": done.startup_s}
    data = {"config": asdict(cfg), "command": command, "t5": t5, "t7": t7, "wall_s": done.wall_s, "times": times}
    data["runs_reused"] = bool(done.reused)
    data["code_version"] = version
    data["catalogue"] = used
    atomic_write(out / "results.json", lambda p: p.write_text(json.dumps(data)))
    return write_markdown(cfg, t5, t7, out, command, done.wall_s, bool(done.reused), version, times, used)


def write_markdown(
    cfg: report.ReportConfig,
    t5: list,
    t7: list,
    out: Path,
    command: str,
    wall_s: float,
    reused: bool = False,
    version: dict | None = None,
    times: dict | None = None,
    catalogue: dict | None = None,
) -> Path:
    """Write ``report.md`` (and the PNGs) from the experiments' results.

    Args:
        cfg: The settings the results were made with.
        t5: Per-seed results of ``report.run_table5``.
        t7: Per-seed results of ``report.run_table7``.
        out: Output folder.
        command: Command line that made the results.
        wall_s: Wall time of the run [s].
        reused: Whether earlier training runs were reused (then ``wall_s`` excludes their training).
        version: ``code_version()`` of the code that made the results; the current one if None.
        times: The sweep's job times and backend (``report_jobs.job_times``); None for older results.
        catalogue: The user catalogue's record (policy.run_catalogue.file_record); None: the shipped one.

    Returns:
        The path of ``report.md``.
    """
    version = version or code_version()
    t5_lines, t5_per = t5_section(t5, out)
    agg = t7_aggregate(t7, list(t7[0]))
    t7_lines = t7_section(agg, out)
    seeds = f"{cfg.seeds} seed{'s' if cfg.seeds > 1 else ''}"
    ci_note = "95 % bootstrap intervals over the seeds" if cfg.seeds > 1 else "one seed: no intervals ([n/a])"
    lines = [
        "# grindcell: the paper's comparison, reproduced",
        "",
        f"Made by `{command or 'grindcell report'}` ({seeds}"
        f"{', QUICK budgets: a smoke test, not a result' if cfg.quick else ''}); code "
        f"{version['package']}, source {version['source_sha256']}.",
        "",
        *catalogue_lines(catalogue),
        *wall_lines(wall_s, reused, times),
        "",
        "Settings: " + ", ".join(f"{k} = {v}" for k, v in asdict(cfg).items()) + ".",
        "",
        *budget_note(cfg),
        *budget_section(t7),
        *(line.strip() for line in report.__doc__.strip().splitlines()[1:]),
        "",
        f"## Table 5 analogue: PPO-BE vs PPO vs TRPO, TR-48 ({ci_note})",
        "",
        *t5_lines,
        "",
        f"## Table 7 analogue: after {cfg.adapt_samples}-sample adaptation on the 5 test tasks ({ci_note})",
        "",
        "Mean abs(d) is mostly set by where in the band a decision maker stops; read it beside the spread "
        "about the aim (RMS of zone means about the controller's aim, or about their mean if it has none) "
        "and the signed mean d. Unfinished: zones that hit the pass limit outside the band.",
        "",
        *t7_lines,
        "",
        "## Beside the paper: where the ordering reproduces and where not",
        "",
        *table5_lines(t5_per, cfg.t5_steps),
        *table7_lines(agg, task_rates(catalogue)),
        *default_dm_lines(agg),
        "## The FLC's rules",
        "",
        "```",
        rules_text(),
        "```",
        "",
    ]
    return atomic_write(out / "report.md", lambda p: p.write_text("\n".join(lines)))


def task_rates(record: dict | None):
    """The report's ``Rates`` (policy.report_compare) with the catalogue of ``record`` (None: the shipped one).

    None when the user catalogue file is gone or has changed since the results were made: the
    statements that recompute a task's removal rate are then left out rather than made with
    other values.
    """
    try:
        catalogue = job_catalogue(record["file"], record["sha256"]) if record is not None else None
    except (ConfigError, OSError, KeyError):
        return None
    return partial(start_rates_mm, line_spacing_mm=ZoneEnvConfig.line_spacing_mm, catalogue=catalogue)


def render(out_dir: str | Path, command: str = "", reused: bool | None = None) -> Path:
    """Rewrite ``report.md`` and the PNGs from the ``results.json`` of an earlier run (no training).

    Args:
        out_dir: The earlier run's output folder.
        command: Command line to state; the one stored in the results if empty.
        reused: Whether that run reused training runs; as stored in the results if None.

    Returns:
        The path of ``report.md``.
    """
    out = Path(out_dir)
    path = out / "results.json"
    if not path.is_file():
        raise ConfigError(f"no results to render: {str(path)!r} does not exist; run the report first")
    data, cfg = read_results(path)
    cmd = command or data.get("command", "")
    reused = data.get("runs_reused", False) if reused is None else reused
    version, times, catalogue = data.get("code_version"), data.get("times"), data.get("catalogue")
    try:
        return write_markdown(cfg, data["t5"], data["t7"], out, cmd, data["wall_s"], reused, version, times, catalogue)
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:  # a results file of another shape
        why = f"{type(exc).__name__} {exc}"
        raise ConfigError(f"results file {str(path)!r} does not hold a report's results: {why}") from None


RESULT_KEYS = ("config", "t5", "t7", "wall_s")
"""Keys a ``results.json`` must have."""


def read_results(path: Path) -> tuple[dict, report.ReportConfig]:
    """The results of an earlier report and their settings, checked; ConfigError names what is wrong."""
    where = f"results file {str(path)!r}"
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"{where} is not readable JSON: {exc}") from None
    missing = [k for k in RESULT_KEYS if not isinstance(data, dict) or k not in data]
    if missing:
        raise ConfigError(f"{where} lacks {', '.join(missing)}; it is not the results.json of `grindcell report`")
    conf = data["config"]
    if not isinstance(conf, dict) or not isinstance(data["t5"], list) or not isinstance(data["t7"], list):
        raise ConfigError(f"{where}: config must be a table and t5, t7 lists")
    for key in ("t5", "t7"):
        rows = data[key]
        if not rows or not all(isinstance(r, dict) and r for r in rows):
            raise ConfigError(f"{where}: {key} must hold one non-empty table per seed")
    known = {f.name for f in fields(report.ReportConfig)}
    unknown = sorted(set(conf) - known)
    if unknown:
        raise ConfigError(f"{where}: config.{unknown[0]}: unknown key; known: {', '.join(sorted(known))}")
    targets = conf.get("t5_targets", report.ReportConfig().t5_targets)
    cfg = report.ReportConfig(**{**conf, "t5_targets": tuple(targets) if isinstance(targets, list) else targets})
    check_config(cfg, f"{where}: config")
    if not len(data["t5"]) == len(data["t7"]) == cfg.seeds:
        raise ConfigError(f"{where}: t5 and t7 must hold {cfg.seeds} seeds' results (config.seeds)")
    return data, cfg


def wall_lines(wall_s: float, reused: bool, times: dict | None) -> list[str]:
    """The header's wall time: the jobs' summed time over every part, and this run's wall time."""
    if times is None:  # results of a report made before the sweep
        note = " (reusing earlier training runs: their training time is not included)" if reused else ""
        return [f"Wall time: {wall_s:.0f} s{note}."]
    earlier = times["jobs"] - times["jobs_this_run"]
    parts = f"; {earlier} of them had finished in earlier runs (parts) of the same command" if earlier else ""
    startup = f" (Ray started in {times['startup_s']:.0f} s)" if times.get("startup_s") else ""
    resumed = ""
    if times.get("earlier_parts_s"):
        resumed += (
            f" Training runs resumed from stopped attempts trained {times['earlier_parts_s']:.0f} s more in those "
            "attempts; the job time above counts only the attempts that finished them."
        )
    if times.get("untimed_jobs"):
        n = times["untimed_jobs"]
        resumed += (
            f" {n} job{'s' if n > 1 else ''} resumed from attempts made before their training time was kept: "
            "the time of those attempts is in neither figure."
        )
    return [
        f"Wall time: the {times['jobs']} jobs took {times['jobs_wall_s']:.0f} s of job time in all{parts}. "
        f"This run: {wall_s:.0f} s of wall time for {times['jobs_this_run']} jobs on {times['backend']}{startup}."
        + resumed
    ]


def budget_note(cfg: report.ReportConfig) -> list[str]:
    """A warning line when the training budget is below the learners' defaults."""
    default = report.ReportConfig().t7_steps
    if cfg.t7_steps >= default:
        return []
    return [
        f"**Budget: every learner trained {cfg.t7_steps} transitions in the Table 7 analogue, "
        f"{100 * cfg.t7_steps / default:.1f} % of MAML-PPO-BE's default meta-training budget ({default}), "
        "to fit this machine's time; the learned decision makers are far from converged and these figures "
        "are not the final word on them.**",
        "",
    ]


def _report(args: argparse.Namespace) -> int:
    if args.render_only and args.catalogue is not None:
        raise UsageError(
            f"--catalogue {args.catalogue} cannot be combined with --render-only: a report is rendered with the "
            "catalogue its results were made with (recorded in results.json); run the report to use another"
        )
    if args.render_only:
        path = render(args.out)
        print(f"report: {path}")
        return 0
    cfg = report.quick_config() if args.quick else report.ReportConfig()
    over = {k: getattr(args, k) for k in ("seeds", "t5_steps", "t7_steps", "zones") if getattr(args, k) is not None}
    cfg = replace(cfg, **over)
    flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in over.items())
    quick = " --quick" if args.quick else ""
    cat = f" --catalogue {args.catalogue}" if args.catalogue is not None else ""
    command = f"grindcell report{quick} {flags} --out {args.out} --runs {args.runs}{cat}".replace("  ", " ")
    sweep = sweep_options(args)
    path = run_report(cfg, args.out, command, args.progress, args.runs, sweep, args.catalogue)
    if path is None:
        return 0
    print(f"report: {path}")
    print(f"plots and results: {path.parent}/*.png, {path.parent / 'results.json'}")
    return 0


REPORT_CATALOGUE_HELP = (
    "user catalogue TOML of [coating.NAME] and [sandpaper.GRIT] tables that adds to or overrides the shipped "
    "one: the report's shipped task sets are trained and evaluated with its values (a runs folder keeps one "
    "catalogue: give a new --runs for another)"
)


def register(subparsers) -> None:
    """Add the ``report`` subcommand to the ``grindcell`` parser."""
    p = subparsers.add_parser("report", help="reproduce the paper's comparison over seeds (Markdown + PNG)")
    p.add_argument("--quick", action="store_true", help="one seed, tiny budgets (a smoke test)")
    hints = typing.get_type_hints(report.ReportConfig, include_extras=True)
    for name, text in (
        ("seeds", "number of seeds (default 5; 1 with --quick)"),
        ("t5_steps", "Table 5 training transitions per target"),
        ("t7_steps", "Table 7 training transitions per learner"),
        ("zones", "evaluation zones per test task"),
    ):
        flag = "--" + name.replace("_", "-")
        p.add_argument(flag, type=cli.arg(hints[name], name), default=None, help=text)
    p.add_argument("--out", type=cli.text, default="reports", help="output folder")
    p.add_argument(
        "--runs",
        type=cli.text,
        default="runs/report",
        help="folder of the jobs: checkpoints and results, reused (a stopped report resumes from them)",
    )
    add_catalogue_argument(p, REPORT_CATALOGUE_HELP)
    p.add_argument("--render-only", action="store_true", help="rewrite report.md from OUT/results.json, no runs")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True, help="show a progress bar")
    add_sweep_arguments(p)
    p.set_defaults(func=_report)
