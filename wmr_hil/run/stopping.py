"""SIGINT and SIGTERM as a stop request, the same in lockstep and on the wall clock.

One :class:`StopSignals` is installed for a whole command (``run``, ``compare``) and
handed to every run (``stop=``). While a run's loop runs, a signal only records the
reason; the loop checks it once per tick (one attribute read) and stops safely: zero
torque commanded, the link shut, the recording closed with the reason, the result kept.
While the command sets a run up (``interruptible()``: building the link, starting a node,
instantiating an FMU) a signal raises :class:`~wmr_hil.exceptions.RunStopped` at once,
so the set-up unwinds through its own clean-up instead of waiting for a timeout.
A third signal, while a stop is already under way, raises ``KeyboardInterrupt`` (the
user insists).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any, Iterator

from wmr_hil.exceptions import RunStopped

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopSignals:
    """SIGINT/SIGTERM -> ``reason`` (``"stopped by SIGTERM"``); re-entrant context manager
    that installs the handlers (main thread only; elsewhere it is a flag nobody sets)."""

    def __init__(self, enabled: bool = True):
        self.reason: str | None = None
        self.signals = 0
        self.enabled = enabled and threading.current_thread() is threading.main_thread()
        self._interruptible = False
        self._depth = 0
        self._old: dict[int, Any] = {}

    def __enter__(self) -> "StopSignals":
        if self._depth == 0 and self.enabled:
            for sig in SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        self._depth += 1
        return self

    def __exit__(self, *exc: object) -> None:
        self._depth -= 1
        if self._depth == 0:
            for sig, old in self._old.items():
                signal.signal(sig, old)
            self._old.clear()

    def _handler(self, signum: int, frame: Any) -> None:
        self.signals += 1
        if self.reason is None:
            self.reason = f"stopped by {signal.Signals(signum).name}"
        if self.signals >= 3:
            raise KeyboardInterrupt(f"{self.reason}; {self.signals} signals: giving up the safe stop")
        if self._interruptible:
            raise RunStopped(self.reason)

    def check(self) -> None:
        """Raise :class:`RunStopped` if a stop was asked for."""
        if self.reason is not None:
            raise RunStopped(self.reason)

    @contextlib.contextmanager
    def interruptible(self) -> Iterator["StopSignals"]:
        """Within: a signal (or one already received) raises RunStopped at once."""
        self.check()
        old = self._interruptible
        self._interruptible = True
        try:
            yield self
        finally:
            self._interruptible = old
