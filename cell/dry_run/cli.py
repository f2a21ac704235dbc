"""The ``dry-run`` subcommand: the control stack against the devices or their loopback emulators."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from cell.dry_run.args import add_arguments, check_args
from models.errors import Interrupted
from models.interrupts import shielded
from models.outputs import atomic_write, prepare_out_dir

EXIT_COMPLETED, EXIT_SAFE_STOP, EXIT_REJECTIONS, EXIT_INTERRUPTED = 0, 3, 4, 130
EXIT_CODES = {
    "completed": EXIT_COMPLETED,
    "completed_with_rejections": EXIT_REJECTIONS,
    "safe_stop": EXIT_SAFE_STOP,
    "interrupted": EXIT_INTERRUPTED,
}


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``dry-run`` subcommand to an ``argparse`` subparsers object.

    Args:
        subparsers: What ``ArgumentParser.add_subparsers()`` returned.

    Returns:
        The subcommand's parser (its handler is set as ``func``).
    """
    p = subparsers.add_parser(
        "dry-run",
        help="run the control stack against the cell hardware (or emulators) at a standoff",
        description="Wall-clock paced dry run through the hardware boundary, with the safety "
        "supervisor and the watchdog; writes an HDF5 log and a JSON report. With --episode it "
        "drives the planned episode's zone passes (the decision maker's F, Rs, Ms) with the tool "
        "at a standoff; otherwise a synthetic raster. Without device addresses it starts the "
        "three emulators on 127.0.0.1. Ctrl-C or SIGTERM runs the safe stop, then writes the log "
        "and the report. Exit status: 0 completed, 4 completed with rejected commands, 3 safe "
        "stop, 130 interrupted, 2 error.",
    )
    add_arguments(p)
    p.set_defaults(func=run_cli)
    return p


def _print_emulators(emus) -> None:
    for d, e in emus.emulators.items():
        print(
            f"emulator {d}: 127.0.0.1:{e.port} pid {e.pid}, faults: python -m cell.dry_run.emulators.inject "
            f"{e.control_port} --help",
            file=sys.stderr,
        )


def _progress(fraction: float, phase: str) -> None:
    print(f"\rdry run: {phase:9s} {100 * fraction:5.1f} %", end="", file=sys.stderr, flush=True)


def run_cli(args: argparse.Namespace) -> int:
    """Run the dry run the parsed arguments describe; print the report and the file paths.

    Every argument, the limits and the register file are checked, and the output folder is
    created and test-written (stale temporary files of a killed run removed), before planning
    or starting anything. Ctrl-C or SIGTERM in the loop runs the safe stop, and the log and the
    report are written; outside the loop (planning, starting the emulators) it ends the run with
    nothing commanded.

    Returns:
        0 completed, 4 completed with rejected commands, 3 stopped by the watchdog, 130
        interrupted (Ctrl-C or SIGTERM: the safe stop ran, the log and report were kept).
    """
    a = check_args(args)
    out = prepare_out_dir(a.out or Path("runs") / time.strftime("dry-run-%Y%m%d-%H%M%S"), "--out")
    log_path = out / "dry_run.h5"
    try:
        # The application is imported here, not at the top, so that `grindcell --help` and the
        # other subcommands start without MuJoCo, Pinocchio and the planner.
        from cell.dry_run.app import dry_run_from_args

        report = dry_run_from_args(a, log_path, _progress, _print_emulators)
    except KeyboardInterrupt as exc:  # inside the loop the signal runs the safe stop instead
        raise Interrupted(
            "outside the control loop (planning, starting or stopping the emulators): no device is left moving"
        ) from exc
    print(file=sys.stderr)
    with shielded():
        report_path = atomic_write(
            out / "report.json", lambda tmp: tmp.write_text(json.dumps(report.to_dict(), indent=1))
        )
    print(report.to_json() if a.json else report.summary())
    if report.status == "interrupted":
        print(f"interrupted: the safe stop ran; kept the log ({report.cycles} cycles) and the report")
    print(f"log: {log_path}")
    print(f"report: {report_path}")
    return EXIT_CODES[report.status]
