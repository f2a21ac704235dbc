"""The ``dry-run`` subcommand: the control stack against the devices or their loopback emulators."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

from cell.dry_run.args import check_args, endpoint, prepare_out
from models.errors import GrindcellError

EXIT_COMPLETED, EXIT_ERROR, EXIT_SAFE_STOP, EXIT_REJECTIONS, EXIT_INTERRUPTED = 0, 2, 3, 4, 130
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
    p.add_argument(
        "--episode",
        nargs="?",
        const="",
        default=None,
        metavar="CONFIG",
        help="dry-run the planned episode (episode TOML; the shipped default without a value)",
    )
    p.add_argument("--zones", type=int, default=1, help="with --episode: zones to dry-run, from the first")
    p.add_argument("--standoff-mm", type=float, default=None, help="with --episode: tool standoff [mm] (20)")
    p.add_argument(
        "--duration-s",
        type=float,
        default=None,
        help="raster duration [s] (default 10); with --episode: cut the trajectory to this long",
    )
    p.add_argument("--rate-hz", type=float, default=500.0, help="control rate [Hz]")
    p.add_argument(
        "--rt-priority", type=int, default=0, help="run the loop under SCHED_FIFO at this priority (1-99); 0: normal"
    )
    p.add_argument(
        "--emulator-rt-priority",
        type=int,
        default=0,
        help="run the emulators under SCHED_FIFO at this priority (1-99; they stand for devices on their own CPUs)",
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (runs/dry-run-<time>)")
    p.add_argument(
        "--trajectory", type=Path, default=None, help=".npz with q (N, 6) [rad] and dt_s; default: synthetic raster"
    )
    p.add_argument(
        "--force-n", type=float, default=None, help="force set-point [N] (raster: 40; episode: the decision maker's)"
    )
    p.add_argument(
        "--spindle-rpm", type=float, default=None, help="spindle speed [rpm] (raster: 400; episode: the decision's)"
    )
    p.add_argument("--feed-mm-s", type=float, default=None, help="with --episode: feed [mm/s] (the decision's)")
    p.add_argument("--limits", type=Path, default=None, help="hardware limits TOML (assets/hil/limits.toml)")
    p.add_argument("--registers", type=Path, default=None, help="register file TOML (assets/hil/registers.toml)")
    p.add_argument("--arm", type=endpoint, default=None, help="arm GJS1 HOST:PORT")
    p.add_argument("--spindle", type=endpoint, default=None, help="spindle Modbus HOST:PORT")
    p.add_argument("--actuator", type=endpoint, default=None, help="actuator Modbus HOST:PORT")
    p.add_argument(
        "--twin",
        default="first-order",
        help="arm emulator twin: 'first-order', 'mujoco' (the plant) or 'module:factory'",
    )
    p.add_argument("--modbus-transport", choices=("inline", "thread"), default="inline")
    p.add_argument(
        "--kinematics",
        choices=("stand-in", "controller"),
        default="controller",
        help="robot model of the supervisor and the retract: the controller's Pinocchio model or the DH stand-in",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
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


def _terminate(signum, frame) -> None:
    raise KeyboardInterrupt  # SIGTERM outside the loop ends the run as Ctrl-C does


def run_cli(args: argparse.Namespace) -> int:
    """Run the dry run the parsed arguments describe; print the report and the file paths.

    Every argument, the limits and the register file are checked, and the output folder is
    created and test-written, before planning or starting anything.

    Returns:
        0 completed, 4 completed with rejected commands, 3 stopped by the watchdog, 130
        interrupted (Ctrl-C or SIGTERM: the safe stop ran, the log and report were kept), 2 on
        an error.
    """
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _run(args)
    except GrindcellError as exc:
        print(f"\ndry-run failed: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("\ndry-run interrupted before the loop started: nothing was commanded or written", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run(args: argparse.Namespace) -> int:
    a = check_args(args)
    out = prepare_out(a.out or Path("runs") / time.strftime("dry-run-%Y%m%d-%H%M%S"))
    # The application is imported here, not at the top, so that `grindcell --help` and the other
    # subcommands start without MuJoCo, Pinocchio and the planner.
    from cell.dry_run.app import dry_run_from_args

    log_path = out / "dry_run.h5"
    report = dry_run_from_args(a, log_path, _progress, _print_emulators)
    print(file=sys.stderr)
    report_path = write_report(report, out / "report.json")
    print(report.to_json() if a.json_out else report.summary())
    if report.status == "interrupted":
        print(f"interrupted: the safe stop ran; kept the log ({report.cycles} cycles) and the report")
    print(f"log: {log_path}")
    print(f"report: {report_path}")
    return EXIT_CODES.get(report.status, EXIT_ERROR)


def write_report(report, path: Path) -> Path:
    """Write the report JSON atomically and return its path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(report.to_dict(), indent=1))
    os.replace(tmp, path)
    return path


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point: ``python -m cell.dry_run.cli dry-run ...``."""
    parser = argparse.ArgumentParser(prog="grindcell")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
