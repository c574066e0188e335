"""Progress of a campaign: runs done and failed, rate, ETA.

On a terminal a tqdm bar; otherwise (a log, a test) a plain line at most every few
seconds and at each tenth of the runs, so a log stays readable.
"""

from __future__ import annotations

import time
from typing import Any, TextIO

FAILED = ("error", "crashed", "timeout")


class Progress:
    def __init__(self, total: int, stream: TextIO, enabled: bool = True, every_s: float = 5.0):
        self.total = total
        self.stream = stream
        self.enabled = enabled
        self.every_s = every_s
        self.done = 0
        self.failed = 0
        self.stopped = 0
        self.t0 = time.monotonic()
        self._last = self.t0
        self._next_tenth = 1
        self._bar = None
        if enabled and getattr(stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="run", file=stream, dynamic_ncols=True,
                             smoothing=0.05, desc="campaign")

    def _postfix(self) -> str:
        return f"failed {self.failed}" + (f", stopped {self.stopped}" if self.stopped else "")

    def update(self, status: str) -> None:
        self.done += 1
        self.failed += status in FAILED
        self.stopped += status == "stopped"
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.set_postfix_str(self._postfix(), refresh=False)
            self._bar.update(1)
            return
        now = time.monotonic()
        tenth = self.done * 10 // max(self.total, 1)
        if now - self._last >= self.every_s or tenth >= self._next_tenth or self.done == self.total:
            self._last = now
            self._next_tenth = tenth + 1
            print(self.line(now), file=self.stream, flush=True)

    def line(self, now: float | None = None) -> str:
        el = (now if now is not None else time.monotonic()) - self.t0
        rate = self.done / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        return (f"  {self.done}/{self.total} runs, {self._postfix()}, {rate * 60:.1f} runs/min, "
                f"ETA {eta:.0f} s")

    def close(self, outcome: Any = None) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
