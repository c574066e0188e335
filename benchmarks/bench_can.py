"""Benchmark: the 1 kHz wall-clock loop over virtual CAN, side by side with raw python-can.

In one run, on one machine state:

1. raw echo, 1 frame: python-can ``virtual`` send -> an echo thread -> recv (the issue's
   baseline, "about 32 us median");
2. raw echo, the link's schedule: 2 frames out (TorqueCmd, SYNC), 4 back (the feedback),
   still raw python-can, no cantools, no plant: what the frame count itself costs;
3. the CAN link in ``wmr_hil.loop.run_realtime`` at 1 kHz (wall mode, simulated drive node
   in a thread serving the reference plant): command-to-feedback latency on the bus (the
   timestamp of the frame completing the answer minus the command's send time), frames
   lost (counter gaps), deadlines missed, loop lateness;
4. the CAN link in lockstep (virtual time): ticks per second.

    .venv/bin/python benchmarks/bench_can.py [--ticks 10000] [--json FILE]

Bounded: ``--ticks`` (default 10000, at most 60000) for every part.
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import sys
import threading
import time
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import can  # noqa: E402

from wmr_hil.bridges.can import CanLink  # noqa: E402
from wmr_hil.controllers import Controller, ControllerSpec  # noqa: E402
from wmr_hil.loop import run_lockstep, run_realtime  # noqa: E402
from wmr_hil.metrics import MetricsAccumulator  # noqa: E402
from wmr_hil.params import InitialState, RobotParams  # noqa: E402
from wmr_hil.schedule import Schedule  # noqa: E402
from wmr_hil.schedule import ScheduledChannel as SC  # noqa: E402
from wmr_hil.trajectories import Circle  # noqa: E402

MAX_TICKS = 60_000
DT = 1e-3


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def summary_us(ns: list[int]) -> dict[str, float]:
    us = [x / 1e3 for x in ns]
    return {"median_us": statistics.median(us) if us else float("nan"),
            "p99_us": pct(us, 0.99), "max_us": max(us) if us else float("nan"), "n": len(us)}


def raw_echo(n: int, out_frames: int, back_frames: int) -> dict[str, float]:
    """Main thread sends ``out_frames``, an echo thread answers each cycle with ``back_frames``."""
    ch = f"bench-raw-{uuid.uuid4().hex[:6]}"
    a, b = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    out = [can.Message(arbitration_id=0x201 + i, data=bytes(8), is_extended_id=False)
           for i in range(out_frames)]
    back = [can.Message(arbitration_id=0x181 + i, data=bytes(8), is_extended_id=False)
            for i in range(back_frames)]
    stop = threading.Event()

    def echo():
        k = 0
        while not stop.is_set():
            m = b.recv(0.05)
            if m is None:
                continue
            k += 1
            if k == out_frames:
                k = 0
                for f in back:
                    b.send(f)

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    lat = []
    lost = 0
    try:
        for _ in range(n):
            t0 = time.perf_counter_ns()
            for f in out:
                a.send(f)
            got = 0
            while got < back_frames:
                if a.recv(1.0) is None:
                    lost += back_frames - got
                    break
                got += 1
            lat.append(time.perf_counter_ns() - t0)
    finally:
        stop.set()
        th.join(2.0)
        a.shutdown()
        b.shutdown()
    return {**summary_us(lat), "lost": lost}


def controller() -> Controller:
    g = dict(kp_v=150, ki_v=0.01, kd_v=0.001, kp_omega=50, ki_omega=0.1, kd_omega=0.001)
    spec = ControllerSpec("ftc", True, True, 5, 5, 0.2, g, v_max_mps=3, omega_max_radps=3)
    return Controller(spec, Circle(), DT)


def schedule() -> Schedule:
    return Schedule([SC("v_loss_frac", "sinusoid", start_s=3, amplitude=0.25, omega_radps=1.0),
                     SC("omega_loss_frac", "step", start_s=3, value=0.3)])


def can_wall(n: int) -> dict[str, object]:
    link = CanLink(RobotParams(), InitialState(), DT, plant="reference", mode="wall",
                   channel=f"bench-wall-{uuid.uuid4().hex[:6]}", latency_samples=MAX_TICKS + 10)
    met = MetricsAccumulator(1.0, n * DT, 3.0)
    res = run_realtime(link, controller(), schedule(), DT, n * DT, met, handle_signals=False,
                       watchdog_timeout_s=1.0)
    st = link.stats()
    return {"latency": summary_us(list(link.latency_ns)), "frames_lost": st["lost"],
            "incomplete": st["incomplete"], "stale_exchanges": st["stale_exchanges"],
            "ticks": res.ticks, "completed": res.completed, "timing": res.timing,
            "node_clamped_steps": st["node"].get("clamped_steps", 0), "bus_load": link.bus_load()["load_percent"]}


def can_lockstep(n: int) -> dict[str, float]:
    link = CanLink(RobotParams(), InitialState(), DT, plant="reference",
                   channel=f"bench-ls-{uuid.uuid4().hex[:6]}")
    met = MetricsAccumulator(1.0, n * DT, 3.0)
    t0 = time.perf_counter()
    res = run_lockstep(link, controller(), schedule(), DT, n * DT, met)
    wall = time.perf_counter() - t0
    return {"ticks": res.ticks, "wall_s": wall, "ticks_per_s": res.ticks / wall,
            "us_per_tick": 1e6 * wall / res.ticks}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=10_000, help=f"ticks per part (<= {MAX_TICKS})")
    ap.add_argument("--json", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    if not 1 <= args.ticks <= MAX_TICKS:
        ap.error(f"--ticks: must be 1..{MAX_TICKS}, got {args.ticks}")
    n = args.ticks
    gc.collect()
    out = {"ticks": n, "python": sys.version.split()[0], "can": can.__version__,
           "switch_interval_s": sys.getswitchinterval()}
    out["raw_echo_1x1"] = raw_echo(n, 1, 1)
    out["raw_echo_2x4"] = raw_echo(n, 2, 4)
    out["can_wall_1khz"] = can_wall(n)
    out["can_lockstep"] = can_lockstep(n)

    r1, r24, w = out["raw_echo_1x1"], out["raw_echo_2x4"], out["can_wall_1khz"]
    lat, tm = w["latency"], w["timing"]
    print(f"bench_can: {n} ticks each, python {out['python']}, python-can {out['can']}, virtual bus")
    print(f"{'':38}{'median us':>11}{'p99 us':>11}{'lost':>7}")
    print(f"{'raw python-can echo, 1 frame each way':38}{r1['median_us']:11.1f}{r1['p99_us']:11.1f}{r1['lost']:7d}")
    print(f"{'raw python-can echo, 2 out / 4 back':38}{r24['median_us']:11.1f}{r24['p99_us']:11.1f}{r24['lost']:7d}")
    print(f"{'CAN link, 1 kHz wall loop (cmd->fb)':38}{lat['median_us']:11.1f}{lat['p99_us']:11.1f}{w['frames_lost']:7d}")
    print(f"  link over raw 1-frame echo at the median: {lat['median_us'] - r1['median_us']:+.1f} us; "
          f"over the raw 2/4 schedule: {lat['median_us'] - r24['median_us']:+.1f} us")
    print(f"  wall loop: {tm['ticks']} ticks, missed deadlines {tm['missed_deadlines']} "
          f"({100 * tm['missed_rate']:.2f} %), lateness p50/p99 {tm['lateness_us']['p50']:.0f}/"
          f"{tm['lateness_us']['p99']:.0f} us, compute p50/p99 {tm['compute_us']['p50']:.0f}/"
          f"{tm['compute_us']['p99']:.0f} us, longest stall {tm['longest_stall_ms']:.1f} ms; "
          f"incomplete sets {w['incomplete']}, bus load {w['bus_load']:.1f} %")
    ls = out["can_lockstep"]
    print(f"CAN link, lockstep: {ls['ticks_per_s']:.0f} ticks/s ({ls['us_per_tick']:.0f} us/tick)")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
