"""Shell tool: inject faults into a running device emulator, or print its wire statistics."""

from __future__ import annotations

import argparse
import json
import sys

from cell.dry_run.emulators.faults import FAULT_TYPES, control_request
from models import args as cli
from models.errors import HardwareError


def main(argv: list[str] | None = None) -> int:
    """Shell entry point: set faults of a running emulator, or print its statistics."""
    ap = argparse.ArgumentParser(description="inject faults into a running grindcell device emulator")
    ap.add_argument("control_port", type=cli.port, help="the emulator's control port (its READY line)")
    ap.add_argument("--delay-s", type=cli.arg(FAULT_TYPES["delay_s"], "delay_s"), default=None, help="reply delay [s]")
    drop = cli.arg(FAULT_TYPES["drop_prob"], "drop_prob")
    ap.add_argument("--drop-prob", type=drop, default=None, help="reply drop probability")
    ap.add_argument("--fault", action=argparse.BooleanOptionalAction, default=None, help="fault bit")
    ap.add_argument("--stall", action=argparse.BooleanOptionalAction, default=None, help="frozen readback")
    args = ap.parse_args(argv)
    faults = {k: v for k, v in vars(args).items() if k != "control_port" and v is not None}
    request = {"op": "faults", **faults} if faults else {"op": "stats"}
    try:
        print(json.dumps(control_request(args.control_port, request)))
    except HardwareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
