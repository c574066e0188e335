"""Benchmark: the 1 kHz wall-clock loop over each drive profile on the virtual bus, beside a
raw python-can echo measured in the same run; and the bus load of each profile.

In one run, on one machine state, alternating in rounds so that host stalls fall on all:

1. raw echo (the baseline): python-can ``virtual``, one frame out, a thread blocked in
   ``recv()`` answering each frame at once; round trip median and p99;
2. each profile (``wmr``, ``cia402``, ``odrive``) in ``wmr_hil.run.loop.run_realtime`` at 1 kHz
   (wall mode, its simulated drives in a thread serving the reference plant):
   command-to-feedback latency on the bus (the completing frame's timestamp minus the
   cycle's send time), p50 and p99, deadlines missed, cycles lost;
3. the bus load of each profile at 1 Mbit/s and 500 kbit/s (worst-case bit stuffing,
   ``busload.profile_load``), with a WARNING above 70 %.

    .venv/bin/python benchmarks/bench_drives.py [--ticks 5000] [--rounds 2] [--json FILE]

Bounded: ``--ticks`` (<= 30000) per profile and round, ``--rounds`` <= 5.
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
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import can  # noqa: E402

from wmr_hil.bridges.can import CanLink  # noqa: E402
from wmr_hil.bridges.can.settings import CAN_CONFIG_DIR  # noqa: E402
from wmr_hil.control.controllers import Controller, ControllerSpec  # noqa: E402
from wmr_hil.run.loop import run_realtime  # noqa: E402
from wmr_hil.control.metrics import MetricsAccumulator  # noqa: E402
from wmr_hil.control.params import InitialState, RobotParams  # noqa: E402
from wmr_hil.seam.schedule import Schedule  # noqa: E402
from wmr_hil.control.trajectories import Circle  # noqa: E402

MAX_TICKS, DT = 30_000, 1e-3
PROFILES = {"wmr": CAN_CONFIG_DIR / "can.toml", "cia402": CAN_CONFIG_DIR / "cia402.toml",
            "odrive": CAN_CONFIG_DIR / "odrive.toml"}


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def summary_us(ns: list[int]) -> dict[str, float]:
    us = [x / 1e3 for x in ns]
    return {"p50_us": statistics.median(us) if us else float("nan"), "p99_us": pct(us, 0.99), "n": len(us)}


def raw_echo(n: int) -> dict[str, float]:
    """The fastest plain echo: a thread blocked in recv() answering each frame at once."""
    ch = f"bench-echo-{uuid.uuid4().hex[:6]}"
    a, b = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    ping = can.Message(arbitration_id=0x201, data=bytes(8), is_extended_id=False)
    pong = can.Message(arbitration_id=0x181, data=bytes(8), is_extended_id=False)
    stop = threading.Event()

    def echo() -> None:
        recv, send = b.recv, b.send
        while not stop.is_set():
            if recv(0.1) is not None:
                send(pong)

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    lat, lost = [], 0
    try:
        for _ in range(200):  # warm-up
            a.send(ping)
            a.recv(1.0)
        for _ in range(n):
            t0 = time.perf_counter_ns()
            a.send(ping)
            if a.recv(1.0) is None:
                lost += 1
                continue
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


def wall(profile: str, n: int) -> dict[str, object]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the bus-load warning: reported below
        link = CanLink(RobotParams(), InitialState(), DT, link_config=PROFILES[profile], plant="reference",
                       mode="wall", channel=f"bench-{profile}-{uuid.uuid4().hex[:6]}",
                       latency_samples=MAX_TICKS + 10)
    met = MetricsAccumulator(1.0, n * DT, 3.0)
    res = run_realtime(link, controller(), Schedule([]), DT, n * DT, met, handle_signals=False,
                       watchdog_timeout_s=1.0)
    st = link.stats()
    return {"latency": summary_us(list(link.latency_ns)), "ticks": res.ticks, "completed": res.completed,
            "missed_deadlines": res.timing["missed_deadlines"], "lost": st["lost"],
            "stale_exchanges": st["stale_exchanges"], "stop_reason": res.stop_reason}


def loads() -> dict[str, dict[str, float]]:
    out = {}
    for p, cfg in PROFILES.items():
        for br in (1_000_000, 500_000):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                try:
                    link = CanLink(RobotParams(), InitialState(), DT, link_config=cfg, plant="reference",
                                   channel=f"bench-load-{uuid.uuid4().hex[:6]}", bitrate=br, load_refuse=10.0,
                                   load_warn=10.0)
                except Exception as exc:  # pragma: no cover - reported, not hidden
                    out[f"{p}@{br}"] = {"error": str(exc)}
                    continue
            d = link.bus_load()
            link.shutdown()
            out[f"{p}@{br}"] = {"load_percent": d["load_percent"], "bits_per_tick": d["bits_per_tick"],
                                "with_plant_faults_percent": 100 * d["load_with_plant_faults"]}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=5000, help=f"ticks per profile and round (<= {MAX_TICKS})")
    ap.add_argument("--rounds", type=int, default=2, help="rounds (<= 5)")
    ap.add_argument("--json", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    if not 1 <= args.ticks <= MAX_TICKS or not 1 <= args.rounds <= 5:
        ap.error("--ticks: 1..30000, --rounds: 1..5")
    n = args.ticks
    gc.collect()
    rounds: list[dict[str, object]] = []
    for _ in range(args.rounds):
        r: dict[str, object] = {"raw_echo": raw_echo(n)}
        for p in PROFILES:
            r[p] = wall(p, n)
        rounds.append(r)
    out = {"ticks": n, "rounds": rounds, "python": sys.version.split()[0], "can": can.__version__,
           "bus_load": loads()}
    print(f"bench_drives: {n} ticks x {args.rounds} rounds, python {out['python']}, "
          f"python-can {out['can']}, virtual bus, 1 kHz wall loop (reference plant)")
    print(f"{'':44}{'p50 us':>9}{'p99 us':>9}{'x echo':>8}{'missed':>8}{'lost':>6}")
    for i, r in enumerate(rounds):
        e = r["raw_echo"]
        print(f"round {i + 1}: {'raw echo (thread blocked in recv), 1 frame':35}{e['p50_us']:9.1f}"
              f"{e['p99_us']:9.1f}{1.0:8.2f}{'-':>8}{e['lost']:6d}")
        for p in PROFILES:
            w = r[p]
            lat = w["latency"]
            ratio = lat["p50_us"] / e["p50_us"]
            print(f"         {p + ' profile, command -> feedback':35}{lat['p50_us']:9.1f}{lat['p99_us']:9.1f}"
                  f"{ratio:8.2f}{w['missed_deadlines']:8d}{w['lost']:6d}"
                  + ("" if w["completed"] else f"  [stopped: {w['stop_reason']}]"))
    print("bus load at 1 kHz (worst-case bit stuffing; warn above 70 %):")
    for k, d in out["bus_load"].items():
        if "error" in d:
            print(f"  {k:18} {d['error']}")
            continue
        warn = "  WARNING: above 70 %" if d["load_percent"] > 70.0 else ""
        if d["load_percent"] > 100.0:
            warn += "; the link refuses it (> link.load_refuse, 100 %)"
        print(f"  {k:18} {d['load_percent']:6.1f} % ({d['bits_per_tick']} bit/tick; "
              f"{d['with_plant_faults_percent']:.1f} % with plant-fault frames every tick){warn}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, default=str) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
