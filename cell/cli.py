"""The ``grindcell`` command line: one subcommand per job, each printing the files it writes."""

from __future__ import annotations

import argparse
import importlib
import sys

from models.errors import GrindcellError

SUBCOMMAND_MODULES = ("policy.cli", "policy.report_cli", "cell.episode_cli", "cell.viewer_cli", "cell.dry_run.cli")
"""Modules that each add their subcommands through ``register(subparsers)``."""


def _calibrate(args: argparse.Namespace) -> int:
    from models.calibration import calibration_rows, format_calibration

    print(format_calibration(calibration_rows(line_spacing_mm=args.line_spacing, usage_s=args.usage)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(prog="grindcell", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    cal = sub.add_parser("calibrate", help="print per-pass removal over the action ranges")
    cal.add_argument("--line-spacing", type=float, default=12.0, help="raster line spacing [mm]")
    cal.add_argument("--usage", type=float, default=30.0, help="sandpaper usage time [s]")
    cal.set_defaults(func=_calibrate)
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except GrindcellError as exc:
        print(f"grindcell {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
