"""The wall-clock loop against what the machine itself allows, same run.

    .venv/bin/python benchmarks/bench_realtime.py [--seconds 30] [--rate 1000] [--rt-priority N]

1. a C loop on ``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` absolute deadlines,
   compiled here with the machine's C compiler, doing no work: the machine's floor;
2. ``wmr-hil``'s loop (``run_scenario(case2, ftc, reference, realtime=True)``) for the
   same duration and rate, on the same deadlines policy (missed slots skipped);
alternating in rounds (default 6 x 5 s each), so both see the same kind of host noise.
Both count a slot as missed when the wake-up comes a whole period or more after its
deadline. Aims (issue 4): missed-deadline rate within 1.2x the C loop's; median
lateness under 20 us. This machine is a shared VM whose host stalls it for tens of ms
several times per ten seconds: compare the two loops, not either with zero.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

C_LOOP = r"""
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <sched.h>
static long long ns(const struct timespec *t) { return (long long)t->tv_sec * 1000000000LL + t->tv_nsec; }
static int cmp(const void *a, const void *b) { long long x = *(const long long *)a, y = *(const long long *)b; return (x > y) - (x < y); }
int main(int argc, char **argv) {
    long long period = atoll(argv[1]), slots = atoll(argv[2]);
    int prio = argc > 3 ? atoi(argv[3]) : 0;
    if (prio > 0) { struct sched_param sp = { .sched_priority = prio }; if (sched_setscheduler(0, SCHED_FIFO, &sp)) perror("sched_setscheduler"); }
    long long *late = malloc(sizeof(long long) * slots), ticks = 0, missed = 0, longest = 0, prev = -1;
    struct timespec now, dl;
    clock_gettime(CLOCK_MONOTONIC, &now);
    long long deadline = ns(&now), slot = 0;
    while (slot < slots) {
        dl.tv_sec = deadline / 1000000000LL; dl.tv_nsec = deadline % 1000000000LL;
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &dl, NULL)) {}
        clock_gettime(CLOCK_MONOTONIC, &now);
        long long wake = ns(&now), l = wake - deadline;
        if (l >= period) { long long sk = l / period; if (sk > slots - slot) sk = slots - slot;
            missed += sk; slot += sk; deadline += sk * period; l -= sk * period; if (slot >= slots) break; }
        if (prev >= 0 && wake - prev > longest) longest = wake - prev;
        prev = wake;
        late[ticks++] = l;
        slot++; deadline += period;
    }
    qsort(late, ticks, sizeof(long long), cmp);
    printf("{\"ticks\": %lld, \"missed_deadlines\": %lld, \"missed_rate\": %.9f, "
           "\"lateness_us\": {\"p50\": %.3f, \"p99\": %.3f, \"max\": %.3f}, \"longest_stall_ms\": %.3f}\n",
           ticks, missed, (double)missed / (double)(ticks + missed), late[ticks / 2] / 1e3,
           late[(long long)(0.99 * ticks)] / 1e3, late[ticks - 1] / 1e3, longest / 1e6);
    return 0;
}
"""


def c_loop(seconds: float, rate: float, prio: int | None) -> dict:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise SystemExit("bench_realtime: no C compiler (cc/gcc) on PATH")
    with tempfile.TemporaryDirectory() as d:
        src, exe = Path(d) / "loop.c", Path(d) / "loop"
        src.write_text(C_LOOP)
        subprocess.run([cc, "-O2", "-o", str(exe), str(src)], check=True)
        period = int(round(1e9 / rate))
        out = subprocess.run([str(exe), str(period), str(int(round(seconds * rate))), str(prio or 0)],
                             check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def py_loop(seconds: float, rate: float, prio: int | None, margin_us: float) -> dict:
    from wmr_hil.run.clock import WallClock
    from wmr_hil.config.scenario import load_scenario
    from wmr_hil.run.runner import run_scenario
    sc = load_scenario(ROOT / "configs/scenarios/case2.toml")
    if abs(rate - 1 / sc.dt_s) > 1e-9:
        raise SystemExit("bench_realtime: --rate must match the scenario's control_rate_hz (1000)")
    clock = WallClock(margin_ns=int(margin_us * 1e3), rt_priority=prio)
    res = run_scenario(sc, "ftc", "reference", duration_s=seconds, realtime=True, clock=clock,
                       handle_signals=False)
    return res.timing


def merge(runs: list[dict]) -> dict:
    """Sum counts over rounds; percentiles: median of the rounds'; max: max."""
    import statistics
    ticks = sum(r["ticks"] for r in runs)
    missed = sum(r["missed_deadlines"] for r in runs)
    out = {"ticks": ticks, "missed_deadlines": missed, "missed_rate": missed / (ticks + missed),
           "longest_stall_ms": max(r["longest_stall_ms"] for r in runs)}
    for key in ("lateness_us", "compute_us"):
        if key in runs[0]:
            out[key] = {"p50": statistics.median(r[key]["p50"] for r in runs),
                        "p99": statistics.median(r[key]["p99"] for r in runs),
                        "max": max(r[key]["max"] for r in runs)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="per loop, in all")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--rt-priority", type=int, default=None)
    ap.add_argument("--spin-margin-us", type=float, default=300.0)
    args = ap.parse_args()
    # alternate the two loops in rounds, so the host's stalls (which dominate the missed
    # slots here) fall on both alike rather than on whichever ran second
    chunk = args.seconds / args.rounds
    cs, ps = [], []
    for _ in range(args.rounds):
        cs.append(c_loop(chunk, args.rate, args.rt_priority))
        ps.append(py_loop(chunk, args.rate, args.rt_priority, args.spin_margin_us))
    c, p = merge(cs), merge(ps)
    print(f"{args.seconds:.0f} s at {args.rate:.0f} Hz each, in {args.rounds} alternating rounds "
          f"of {chunk:.1f} s (SCHED_FIFO {args.rt_priority or 'off'}); percentiles are the "
          "rounds' medians, max/stall their maxima")
    print(f"{'':<34}{'C clock_nanosleep':>18}{'wmr-hil (ftc+ref)':>20}")

    def row(label, a, b, fmt="{:.2f}"):
        print(f"{label:<34}{fmt.format(a):>18}{fmt.format(b):>20}")

    row("ticks", c["ticks"], p["ticks"], "{:d}")
    row("missed deadlines", c["missed_deadlines"], p["missed_deadlines"], "{:d}")
    row("missed rate [%]", 100 * c["missed_rate"], 100 * p["missed_rate"], "{:.4f}")
    for k in ("p50", "p99", "max"):
        row(f"lateness {k} [us]", c["lateness_us"][k], p["lateness_us"][k])
    row("longest stall [ms]", c["longest_stall_ms"], p["longest_stall_ms"])
    print(f"{'compute p50 / p99 [us]':<34}{'(no work)':>18}"
          f"{p['compute_us']['p50']:>12.2f} / {p['compute_us']['p99']:.2f}")
    ratio = (p["missed_rate"] / c["missed_rate"]) if c["missed_rate"] else float("inf") if p["missed_rate"] else 1.0
    print(f"\nmissed-rate ratio wmr-hil / C: {ratio:.2f} (aim <= 1.2); "
          f"median lateness {p['lateness_us']['p50']:.1f} us (aim < 20)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
