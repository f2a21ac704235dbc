"""The ``grindcell`` command line: one subcommand per job, each printing the files it writes.

Every argument is checked by the parser (models.args) before the subcommand starts; a bad
one, like any GrindcellError, is printed as one line (exit 2), never as a traceback. Ctrl-C
and SIGTERM stop a job at a clean point; it prints what it kept and exits 130.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

from models import args as cli
from models.errors import GrindcellError, Interrupted, UsageError
from models.interrupts import sigterm_raises_interrupt
from models.schema import Real

SUBCOMMAND_MODULES = ("policy.cli", "policy.report_cli", "cell.episode_cli", "cell.viewer_cli", "cell.dry_run.cli")
"""Modules that each add their subcommands through ``register(subparsers)``."""
MODULE_OF = {
    "train": "policy.cli",
    "evaluate": "policy.cli",
    "report": "policy.report_cli",
    "episode": "cell.episode_cli",
    "view": "cell.viewer_cli",
    "dry-run": "cell.dry_run.cli",
}
"""Where each subcommand lives, so a command imports only its own module (a fast start, and
errors in its arguments reported at once); a name not listed here loads every module."""
EXIT_ERROR, EXIT_INTERRUPTED = 2, 130


def _calibrate(args: argparse.Namespace) -> int:
    from models.calibration import calibration_rows, format_calibration
    from models.catalogue import load_catalogue

    catalogue = load_catalogue(args.catalogue)
    print(format_calibration(calibration_rows(catalogue, line_spacing_mm=args.line_spacing, usage_s=args.usage)))
    return 0


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: every subcommand, or only ``command``'s module when it is known."""
    parser = cli.Parser(prog="grindcell", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    cal = sub.add_parser("calibrate", help="print per-pass removal over the action ranges")
    spacing, usage = cli.arg(Real[1.0, 100.0], "line_spacing_mm"), cli.arg(Real[0.0, 3600.0], "usage_s")
    cal.add_argument("--line-spacing", type=spacing, default=12.0, help="raster line spacing [mm], 1-100")
    cal.add_argument("--usage", type=usage, default=30.0, help="sandpaper usage time [s], 0-3600")
    cal.add_argument(
        "--catalogue",
        type=cli.catalogue_file,
        default=None,
        metavar="FILE",
        help="user catalogue that adds to or overrides the shipped coatings and sandpapers",
    )
    cal.set_defaults(func=_calibrate)
    wanted = (MODULE_OF[command],) if command in MODULE_OF else () if command == "calibrate" else SUBCOMMAND_MODULES
    for name in wanted:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script: run one subcommand, turning errors and signals into exit codes."""
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    old_term = signal.getsignal(signal.SIGTERM)
    sigterm_raises_interrupt()
    try:
        args = build_parser(command).parse_args(argv)
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"{exc.usage}grindcell {command or ''}: error: {exc}".replace("  :", ":"), file=sys.stderr)
        return EXIT_ERROR
    except Interrupted as exc:
        print(f"grindcell {command}: interrupted: {exc}", file=sys.stderr)
        for path in exc.kept:
            print(f"kept: {path}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except GrindcellError as exc:
        print(f"grindcell {command}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt as exc:
        why = exc.args[0] if exc.args else "Ctrl-C"
        print(f"grindcell {command}: interrupted by {why}; every file written so far is complete", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


if __name__ == "__main__":
    sys.exit(main())
