"""Clocks for the loop: virtual (lockstep) and wall (absolute deadlines, sleep then spin).

The loop is the only code that reads a clock, and it reads it only through these.
All times are integer nanoseconds on a monotonic clock.
"""

from __future__ import annotations

import logging
import os
import time
import warnings

log = logging.getLogger(__name__)


class VirtualClock:
    """Lockstep: time is the tick count times the period; nothing sleeps."""

    virtual = True

    def __init__(self) -> None:
        self._now = 0

    def now_ns(self) -> int:
        return self._now

    def sleep_until(self, deadline_ns: int) -> None:
        if deadline_ns > self._now:
            self._now = deadline_ns


class WallClock:
    """Absolute deadlines on ``time.monotonic_ns``: sleep until ``margin_ns`` before the
    deadline, then spin. The spin does not yield the CPU (``spin_yield=False``: a yielding
    spin measured ~50 us median lateness here, a plain one ~3 us); other Python threads
    (a CAN virtual bus node, zenoh callbacks) still get the interpreter because the loop
    shortens the interpreter's switch interval to 50 us for the run.

    ``rt_priority`` (1-99) asks for SCHED_FIFO and ``cpu`` pins the process to one CPU,
    where permitted; where not, a warning says so and the loop runs without.
    """

    virtual = False

    def __init__(self, margin_ns: int = 300_000, rt_priority: int | None = None,
                 cpu: int | None = None, spin_yield: bool = False):
        if margin_ns < 0:
            raise ValueError(f"margin_ns: must be >= 0, got {margin_ns}")
        self.margin_ns = margin_ns
        self.spin_yield = spin_yield
        self.realtime: dict[str, object] = {"sched_fifo": False, "cpu": None}
        if rt_priority is not None:
            self._set_fifo(rt_priority)
        if cpu is not None:
            self._set_cpu(cpu)

    def _set_fifo(self, prio: int) -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            self.realtime["sched_fifo"] = prio
        except (AttributeError, PermissionError, OSError) as exc:
            warnings.warn(f"realtime: SCHED_FIFO priority {prio} not permitted ({exc}); "
                          "running with the normal scheduler", RuntimeWarning, stacklevel=3)

    def _set_cpu(self, cpu: int) -> None:
        try:
            os.sched_setaffinity(0, {cpu})
            self.realtime["cpu"] = cpu
        except (AttributeError, PermissionError, OSError) as exc:
            warnings.warn(f"realtime: CPU affinity {{{cpu}}} not permitted ({exc}); "
                          "running unpinned", RuntimeWarning, stacklevel=3)

    def restore(self) -> None:
        if self.realtime["sched_fifo"]:
            try:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass

    now_ns = staticmethod(time.monotonic_ns)

    def sleep_until(self, deadline_ns: int) -> None:
        now = time.monotonic_ns()
        coarse = deadline_ns - self.margin_ns - now
        if coarse > 0:
            time.sleep(coarse * 1e-9)
        if self.spin_yield:
            sleep = time.sleep
            while time.monotonic_ns() < deadline_ns:
                sleep(0)
        else:
            while time.monotonic_ns() < deadline_ns:
                pass


class ScriptedClock:
    """For tests: a wall-like clock in virtual time. Each ``sleep_until`` lands on the
    deadline plus the next scripted delay (ns), so stalls and late wake-ups are exact;
    ``advance(ns)`` models compute time."""

    virtual = False

    def __init__(self, delays_ns: dict[int, int] | None = None, compute_ns: int = 0):
        self._now = 1_000_000_000
        self.delays = dict(delays_ns or {})
        self.compute_ns = compute_ns
        self.calls = 0

    def now_ns(self) -> int:
        return self._now

    def sleep_until(self, deadline_ns: int) -> None:
        delay = self.delays.get(self.calls, 0)
        self.calls += 1
        self._now = max(self._now, deadline_ns) + delay

    def advance(self, ns: int) -> None:
        self._now += ns
