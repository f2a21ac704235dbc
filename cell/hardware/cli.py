"""The ``dry-run`` subcommand: HIL dry run against the devices or their loopback emulators."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from cell.hardware.dry_run import DryRunConfig, run_dry_run
from cell.hardware.dry_run_report import DryRunReport
from cell.hardware.episode_trajectory import STANDOFF_MM, episode_trajectory
from cell.hardware.kinematics import ControllerKinematics, make_kinematics
from cell.hardware.limits import load_limits
from cell.hardware.stack import (
    Endpoints,
    default_trajectory,
    dry_run_on_emulators,
    network_backend,
    supervised,
)
from cell.hardware.trajectory import load_trajectory
from models.errors import ConfigError, GrindcellError

EXIT_COMPLETED, EXIT_ERROR, EXIT_SAFE_STOP = 0, 2, 3


def _endpoint(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} must be HOST:PORT, e.g. 192.168.1.20:502")
    return host, int(port)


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
        "three emulators on 127.0.0.1.",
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
    p.add_argument(
        "--standoff-mm", type=float, default=STANDOFF_MM, help="with --episode: tool standoff along the normal [mm]"
    )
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
    p.add_argument("--limits", type=Path, default=None, help="safety limits TOML")
    p.add_argument("--registers", type=Path, default=None, help="Modbus register map TOML")
    p.add_argument("--arm", type=_endpoint, default=None, help="arm GJS1 HOST:PORT")
    p.add_argument("--spindle", type=_endpoint, default=None, help="spindle Modbus HOST:PORT")
    p.add_argument("--actuator", type=_endpoint, default=None, help="actuator Modbus HOST:PORT")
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
            f"emulator {d}: 127.0.0.1:{e.port} pid {e.pid}, faults: python -m cell.hardware.emulators.inject "
            f"{e.control_port} --help",
            file=sys.stderr,
        )


def _progress(fraction: float, phase: str) -> None:
    print(f"\rdry run: {phase:9s} {100 * fraction:5.1f} %", end="", file=sys.stderr, flush=True)


def _trajectory(args: argparse.Namespace, period: float, arm, limits):
    """The trajectory the arguments ask for: a saved one, the planned episode, or the raster."""
    if args.trajectory is not None and args.episode is not None:
        raise ConfigError("give --trajectory or --episode, not both")
    if args.trajectory is not None:
        return load_trajectory(args.trajectory)
    if args.episode is not None:
        if not isinstance(arm, ControllerKinematics):
            raise ConfigError("--episode needs --kinematics controller (the planner's robot model)")
        print("planning the episode ...", file=sys.stderr)
        traj = episode_trajectory(
            args.episode or None,
            args.zones,
            args.standoff_mm,
            period,
            args.force_n,
            args.spindle_rpm,
            args.feed_mm_s,
            limits,
        )
        return traj if args.duration_s is None else traj.head(args.duration_s)
    force = 40.0 if args.force_n is None else args.force_n
    rpm = 400.0 if args.spindle_rpm is None else args.spindle_rpm
    return default_trajectory(10.0 if args.duration_s is None else args.duration_s, period, force, rpm, arm)


def run_cli(args: argparse.Namespace) -> int:
    """Run the dry run the parsed arguments describe; print the report and the file paths.

    Returns:
        0 when it completed, 3 when the watchdog stopped it safely, 2 on an error.
    """
    try:
        config = DryRunConfig(rate_hz=args.rate_hz, rt_priority=args.rt_priority)
        period = 1.0 / config.rate_hz
        limits = load_limits(args.limits)
        arm = make_kinematics(args.kinematics)
        traj = _trajectory(args, period, arm, limits)
        out = args.out or Path("runs") / time.strftime("dry-run-%Y%m%d-%H%M%S")
        log_path = out / "dry_run.h5"
        given = [e for e in (args.arm, args.spindle, args.actuator) if e is not None]
        if given and len(given) != 3:
            raise ConfigError("give all of --arm, --spindle and --actuator, or none (emulators)")
        if given:
            ep = Endpoints(args.arm, args.spindle, args.actuator)
            with network_backend(ep, period, args.registers, args.modbus_transport) as backend:
                hw = supervised(backend, limits, period, arm)
                report = run_dry_run(hw, traj, limits, log_path, config, arm, _progress)
        else:
            extra = {"arm": ("--twin", args.twin)}
            report = dry_run_on_emulators(
                log_path,
                traj,
                limits,
                config,
                args.registers,
                extra,
                _progress,
                args.modbus_transport,
                arm,
                _print_emulators,
                emulator_rt_priority=args.emulator_rt_priority,
            )
    except GrindcellError as exc:
        print(f"\ndry-run failed: {exc}", file=sys.stderr)
        return EXIT_ERROR
    print(file=sys.stderr)
    report_path = write_report(report, out / "report.json")
    print(report.to_json() if args.json else report.summary())
    print(f"log: {log_path}")
    print(f"report: {report_path}")
    return EXIT_COMPLETED if report.status == "completed" else EXIT_SAFE_STOP


def write_report(report: DryRunReport, path: Path) -> Path:
    """Write the report JSON atomically and return its path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(report.to_dict(), indent=1))
    os.replace(tmp, path)
    return path


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point: ``python -m cell.hardware.cli dry-run ...``."""
    parser = argparse.ArgumentParser(prog="grindcell")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
