"""Children that a test interrupts start as a foreground command would, whoever started the suite.

A command started with ``&`` from a non-interactive shell (a CI script, ``nohup ... &``) has
SIGINT ignored, its children inherit that, and Python then installs no KeyboardInterrupt
handler: a test's Ctrl-C would never arrive. ``as_foreground`` restores the default SIGINT
disposition in the child before it runs.
"""

from __future__ import annotations

import signal


def as_foreground() -> None:
    """``preexec_fn`` of a child that a test sends SIGINT: the default disposition, as at a terminal."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
