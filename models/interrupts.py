"""Ctrl-C and SIGTERM as one clean stop: handled at points where everything written is complete.

``sigterm_raises_interrupt()`` makes SIGTERM raise KeyboardInterrupt like Ctrl-C, so one
``except KeyboardInterrupt`` stops a run on either. ``InterruptRequest`` defers both to a
clean point: the first signal only sets ``requested`` (the loop stops after its current
step), a second one raises at once. ``shielded()`` holds them off while a file set is
written and raises when it is done. Signal handlers can only be installed from the main
thread; elsewhere these helpers do nothing and the signals act as usual.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals that stop a run."""


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def sigterm_raises_interrupt() -> None:
    """From now on SIGTERM raises KeyboardInterrupt in the main thread (as Ctrl-C does)."""
    if _main_thread():
        signal.signal(signal.SIGTERM, _raise_interrupt)


class InterruptRequest:
    """While entered, SIGINT/SIGTERM set ``requested`` (the signal's name); a second one raises.

    The dry run's control loop enters one with ``second_raises=False``: it checks
    ``requested`` every cycle and, once set, runs the whole safe stop, whatever else arrives.

    Args:
        second_raises: Raise KeyboardInterrupt at the second signal (False: keep deferring).
    """

    def __init__(self, second_raises: bool = True):
        self.second_raises = second_raises
        self.requested: str | None = None
        self._old: dict = {}

    def _handle(self, signum, frame) -> None:
        if self.requested is not None and self.second_raises:
            raise KeyboardInterrupt(signal.Signals(signum).name)
        self.requested = self.requested or signal.Signals(signum).name

    def __enter__(self) -> InterruptRequest:
        if _main_thread():
            self._old = {s: signal.signal(s, self._handle) for s in SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)
        self._old = {}


@contextlib.contextmanager
def shielded() -> Iterator[InterruptRequest]:
    """Hold SIGINT/SIGTERM off for the block; raise KeyboardInterrupt after it if one came."""
    with InterruptRequest(second_raises=False) as req:
        yield req
    if req.requested is not None:
        raise KeyboardInterrupt(req.requested)


__all__ = ["SIGNALS", "InterruptRequest", "shielded", "sigterm_raises_interrupt"]
