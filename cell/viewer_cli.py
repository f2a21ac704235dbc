"""The ``grindcell view`` subcommand: serve the cell, or replay a recording, in the browser."""

from __future__ import annotations

import argparse
import threading

from cell.listen import DEFAULT_HOST, DEFAULT_PORT, check_bind
from models import args as cli


def register(subparsers) -> None:
    """Add ``view [RECORDING]`` to the grindcell subcommands."""
    p = subparsers.add_parser(
        "view",
        help="show the cell, or replay an episode recording, in a browser (viser)",
        description="Serve the viewer until Ctrl-C. No browser is opened; open the printed URL.",
    )
    p.add_argument(
        "recording", nargs="?", type=cli.text, help="episode recording (.h5); without it the default scene is shown"
    )
    p.add_argument(
        "--host",
        type=cli.text,
        default=DEFAULT_HOST,
        help="interface to bind (default %(default)s, this machine only; 0.0.0.0 exposes it)",
    )
    p.add_argument(
        "--port", type=cli.port, default=DEFAULT_PORT, help="port (default %(default)s; the next free one if busy)"
    )
    p.set_defaults(func=_view)


def _view(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    """Run the viewer until Ctrl-C (or until ``stop`` is set, for tests); the address is checked first."""
    check_bind(args.host, args.port)
    from cell.recording import load_recording

    rec = load_recording(args.recording) if args.recording else None  # RecordingError -> cli prints it
    if rec is not None:
        from cell.viewer.replay import ReplayViewer

        viewer = ReplayViewer(rec, host=args.host, port=args.port)
        what = f"replaying {args.recording} ({len(rec.passes['zone'])} passes, {viewer.timeline.end_s:.0f} s)"
        if rec.attrs.get("complete", True) is False:
            what += f", incomplete: stopped by {rec.attrs.get('stopped', 'an interrupt')}"
    else:
        from cell.viewer.server import CellViewer

        viewer = CellViewer(host=args.host, port=args.port)
        what = "showing the default cell scene"
    print(f"grindcell view: {what} at {viewer.url} (Ctrl-C to stop)", flush=True)
    stop = stop or threading.Event()
    try:
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        print("grindcell view: stopped", flush=True)
    finally:
        viewer.close()
    return 0
