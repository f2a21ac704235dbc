"""The command-line options every sweep takes: ``--workers``, ``--address`` and ``--max-jobs``."""

from __future__ import annotations

import argparse

from models import args as cli
from models.schema import Count
from policy.sweep.runner import SweepOptions

MAX_JOBS = cli.arg(Count[1, 10**9], "max_jobs")
"""``--max-jobs``: unfinished jobs to run in this call, at least 1."""


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--workers``, ``--address`` and ``--max-jobs`` (all checked types) to ``parser``."""
    parser.add_argument(
        "--workers",
        type=cli.workers,
        default=None,
        help="parallel jobs (default: one per core on a local Ray; 1: in process, without Ray)",
    )
    parser.add_argument(
        "--address", type=cli.address, default=None, help="HOST:PORT of a running Ray cluster to fan the jobs out on"
    )
    parser.add_argument(
        "--max-jobs",
        type=MAX_JOBS,
        default=None,
        help="run at most this many unfinished jobs, then stop (the same command continues: a sweep in parts)",
    )


def sweep_options(args: argparse.Namespace) -> SweepOptions:
    """The SweepOptions of parsed arguments."""
    return SweepOptions(workers=args.workers, address=args.address, max_jobs=args.max_jobs)


__all__ = ["add_sweep_arguments", "sweep_options"]
