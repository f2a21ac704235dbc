"""Ctrl-C and SIGTERM during a dry run: noted, so that the loop runs the safe stop instead of dying."""

from __future__ import annotations

import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class OperatorStop:
    """While entered, SIGINT and SIGTERM set ``signal_name`` instead of raising or killing.

    The dry run's loop checks ``signal_name`` every cycle and, once it is set, runs the whole
    safe stop (retract, spindle ramp-down, zero force), writes the log and the report and
    returns; a second signal during the stop changes nothing (the stop ends within its
    timeout). Outside the main thread (where Python cannot take signals) it does nothing.
    The previous handlers are restored on exit.
    """

    def __init__(self) -> None:
        self.signal_name = ""
        self._previous: dict[int, object] = {}

    def _note(self, signum: int, frame) -> None:
        if not self.signal_name:
            self.signal_name = signal.Signals(signum).name

    def __enter__(self) -> OperatorStop:
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self._previous[s] = signal.signal(s, self._note)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous.clear()
