"""Helpers shared by the benchmarks: machine state, robust summaries, round tables.

Every benchmark measures its baseline in the same run, in rounds that alternate the
candidate and the baseline (so a host stall falls on both), and prints the best and the
median over the rounds of each figure and of each ratio.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from typing import Iterable


def loadavg() -> str:
    try:
        with open("/proc/loadavg", encoding="ascii") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "n/a"


def machine_state(label: str = "") -> str:
    """One line: time, load average (1/5/15 min), CPUs, Python."""
    return (f"{label}{time.strftime('%Y-%m-%d %H:%M:%S')}  load {loadavg()}  "
            f"cpus {os.cpu_count()}  python {platform.python_version()}  "
            f"{platform.machine()}")


def median(xs: Iterable[float]) -> float:
    xs = list(xs)
    return statistics.median(xs) if xs else float("nan")


def pct(xs: Iterable[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))] if s else float("nan")


def us(ns: Iterable[int]) -> list[float]:
    return [x / 1e3 for x in ns]


class Rounds:
    """Per-round figures of named quantities; ``table`` prints best and median of N.

    ``lower_is_better`` decides what "best" is (min for times and ratios of times)."""

    def __init__(self) -> None:
        self.data: dict[str, list[float]] = {}

    def add(self, name: str, value: float) -> None:
        self.data.setdefault(name, []).append(value)

    def best(self, name: str) -> float:
        return min(self.data[name])

    def median(self, name: str) -> float:
        return median(self.data[name])

    def table(self, names: list[tuple[str, str]] | None = None, unit: str = "us",
              out=sys.stdout) -> None:
        names = names or [(n, n) for n in self.data]
        width = max(len(label) for _, label in names) + 2
        n = max((len(v) for v in self.data.values()), default=0)
        print(f"{'':<{width}}{'best':>10}{'median':>10}   (of {n} rounds, {unit})", file=out)
        for key, label in names:
            if key in self.data:
                print(f"{label:<{width}}{self.best(key):>10.2f}{self.median(key):>10.2f}",
                      file=out)
