"""The 1 kHz loop over zenoh against a raw zenoh ping-pong between the same two processes.

    .venv/bin/python benchmarks/bench_zenoh.py [--ticks 10000] [--plant reference|fmu]

One link, one node process (spawned by the link, loopback only). In the same run:
  - raw: ``link.ping()``: put 35 bytes (a SYNC's size) on wmr/<robot>/diag/ping, the node's
    callback echoes the payload untouched on .../pong, the link's callback wakes the caller.
    Paced at 1 kHz on the same wall clock, so both sides sleep and wake as in the loop.
  - loop: ``wmr_hil.loop.run_realtime`` at 1 kHz (case-2-like ftc run) with the link in
    lockstep mode: each tick's ``exchange`` is a SYNC -> plant step -> STATE round trip;
    timed around every ``exchange`` call.
  Order: raw (half), loop, raw (other half), so drift shows up in both. A back-to-back
  (unpaced) raw figure is printed for context: on a VM, waking an idle process costs more
  than the transport itself.
Prints median and p99 of both, the ratio of the medians (aim, issue 6: <= 1.3) and the
loop's timing statistics. Numbers depend heavily on the machine (a 2-vCPU VM here).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wmr_hil.bridges.zenoh import ZenohLink  # noqa: E402
from wmr_hil.clock import WallClock  # noqa: E402
from wmr_hil.controllers import Controller, ControllerSpec  # noqa: E402
from wmr_hil.loop import run_realtime  # noqa: E402
from wmr_hil.metrics import MetricsAccumulator  # noqa: E402
from wmr_hil.schedule import Schedule  # noqa: E402
from wmr_hil.schedule import ScheduledChannel as SC  # noqa: E402
from wmr_hil.trajectories import Circle  # noqa: E402


def pct(xs: list[int], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] / 1e3


def raw_pingpong(link: ZenohLink, n: int, clock: WallClock, period_ns: int) -> list[int]:
    out: list[int] = []
    ns = time.perf_counter_ns
    deadline = clock.now_ns()
    for _ in range(n):
        deadline += period_ns
        clock.sleep_until(deadline)
        t0 = ns()
        link.ping()
        out.append(ns() - t0)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=10000, help="loop ticks and raw pings (default 10000)")
    ap.add_argument("--plant", choices=("reference", "fmu"), default="reference")
    args = ap.parse_args(argv)
    if args.ticks < 10:
        ap.error(f"--ticks: must be >= 10, got {args.ticks}")
    dt = 1e-3
    period = int(dt * 1e9)
    n = args.ticks
    g = dict(kp_v=150, ki_v=0.01, kd_v=0.001, kp_omega=50, ki_omega=0.1, kd_omega=0.001)
    spec = ControllerSpec("ftc", True, True, 5, 5, 0.2, g, v_max_mps=3, omega_max_radps=3)
    sched = Schedule([SC("v_loss_frac", "sinusoid", start_s=3, amplitude=0.25, omega_radps=1.0),
                      SC("omega_loss_frac", "step", start_s=3, value=0.3)])

    link = ZenohLink(dt_s=dt, mode="lockstep", node="process", plant=args.plant)
    clock = WallClock()
    rtt: list[int] = []
    inner_exchange = link.exchange
    inner_shutdown = link._shutdown

    def timed_exchange(tl: float, tr: float, h: float):
        t0 = time.perf_counter_ns()
        m = inner_exchange(tl, tr, h)
        rtt.append(time.perf_counter_ns() - t0)
        return m

    link.exchange = timed_exchange  # type: ignore[method-assign]
    # the loop shuts its link down at the end; keep the session and node for the second
    # raw half (same two processes), release them afterwards
    link._shutdown = lambda: None  # type: ignore[method-assign]
    try:
        for _ in range(200):  # warm-up
            link.ping()
        b2b = []
        for _ in range(min(n, 2000)):
            t0 = time.perf_counter_ns()
            link.ping()
            b2b.append(time.perf_counter_ns() - t0)
        raw = raw_pingpong(link, n // 2, clock, period)
        res = run_realtime(link, Controller(spec, Circle(), dt), sched, dt, n * dt,
                           MetricsAccumulator(1.0, n * dt, 3.0), clock=WallClock(),
                           handle_signals=True, watchdog_timeout_s=1.0)
        raw += raw_pingpong(link, n - n // 2, clock, period)
    finally:
        inner_shutdown()
        clock.restore()

    rm, r99 = pct(raw, 0.5), pct(raw, 0.99)
    lm, l99 = pct(rtt, 0.5), pct(rtt, 0.99)
    tm = res.timing or {}
    print(f"zenoh over loopback, 2 processes, {n} samples each, plant={args.plant}")
    print(f"{'':34s} {'median us':>10s} {'p99 us':>10s}")
    print(f"{'raw ping-pong, back to back':34s} {pct(b2b, 0.5):10.1f} {pct(b2b, 0.99):10.1f}")
    print(f"{'raw ping-pong (35 B, 1 kHz)':34s} {rm:10.1f} {r99:10.1f}")
    print(f"{'loop exchange (SYNC->STATE)':34s} {lm:10.1f} {l99:10.1f}")
    print(f"ratio loop/raw at the median: {lm / rm:.2f} (aim <= 1.3)")
    print(f"loop: completed={res.completed} ticks={res.ticks} "
          f"missed={tm.get('missed_deadlines')} lateness p50/p99 = "
          f"{tm.get('lateness_us', {}).get('p50')}/{tm.get('lateness_us', {}).get('p99')} us, "
          f"compute p50/p99 = {tm.get('compute_us', {}).get('p50')}/"
          f"{tm.get('compute_us', {}).get('p99')} us")
    print(f"link: {link.stats()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
