"""CAN (python-can ``virtual``): the lockstep loop per tick against the fastest plain
python-can one-frame echo, and the 1 kHz wall-clock loop, in one run.

    .venv/bin/python benchmarks/bench_can.py [--ticks 2000] [--rounds 7] [--plant fmu|reference]
                                             [--wall-ticks 5000] [--json FILE]

Each round (the order inside a round alternates between rounds) measures:
  raw one-frame echoes, plain python-can, two buses on one virtual channel, 8-byte frames:
    - ``thread``: an echo thread blocked in ``recv()`` answers each frame;
    - ``notifier``: a ``can.Notifier`` listener (its own thread) answers each frame;
    - ``inline``: the echoing bus is read and answered on the caller's thread (no thread
      hand-off at all: what python-can's frames cost by themselves);
    the fastest of the three medians is the round's baseline. For context the same three
    with the link's own schedule (2 frames out, 4 back) are measured too.
  the CAN link in lockstep (virtual time), case 2, ``ftc``, fault layer, metrics and
  isolation, exactly as ``wmr-hil compare case2 --plant can`` runs it (one tick: plant
  fault frames when they change, TorqueCmd, SYNC; WheelFbLeft/Right, PoseXY, PoseTheta):
    - ``inline``: the simulated drive node served on the caller's thread (the default,
      ``link.inline_node = true``);
    - ``thread``: the node on its own thread (``link.inline_node = false``);
    - ``inline, stock bus``: inline, on python-can's own ``VirtualBus`` instead of the
      link's ``FastVirtualBus`` (bridges/can/vbus.py: the same bus without ``deepcopy``).
  Per tick = the median gap between consecutive ticks, and the mean (the run's wall time
  per tick, which includes the scheduler's preemptions).
After the rounds, once: the 1 kHz wall-clock loop (``run_realtime``, node thread serving the
reference plant) for ``--wall-ticks``: command-to-feedback latency on the bus, frames lost.
Aim (issue 14): lockstep per tick <= 1.5 x the fastest raw one-frame echo. Bounded: about
2-3 s per round and ``--wall-ticks`` ms for the wall loop (well under a minute in all).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import can  # noqa: E402
from can.interfaces.virtual import VirtualBus  # noqa: E402

from benchutil import Rounds, machine_state, median, pct  # noqa: E402

from wmr_hil.bridges.can import CanLink, faultbus  # noqa: E402
from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.control.controllers import Controller  # noqa: E402
from wmr_hil.sensing.isolation import Isolator  # noqa: E402
from wmr_hil.run.loop import run_lockstep, run_realtime  # noqa: E402
from wmr_hil.resources import resolve_scenario  # noqa: E402
from wmr_hil.run.runner import build_metrics  # noqa: E402

MAX_TICKS = 60_000


def _buses():
    ch = f"bench-raw-{uuid.uuid4().hex[:8]}"
    return can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)


def _frames(k: int, base: int) -> list[can.Message]:
    return [can.Message(arbitration_id=base + i, data=bytes(8), is_extended_id=False)
            for i in range(k)]


def raw_echo(kind: str, n: int, out_k: int = 1, back_k: int = 1) -> list[int]:
    """Round trips (ns) of ``out_k`` frames out and ``back_k`` back; see the module doc."""
    a, b = _buses()
    out, back = _frames(out_k, 0x201), _frames(back_k, 0x181)
    stop = threading.Event()
    helper = None
    notifier = None
    got = [0]

    def answer(_m=None):
        got[0] += 1
        if got[0] == out_k:
            got[0] = 0
            for f in back:
                b.send(f)

    if kind == "thread":
        def echo():
            while not stop.is_set():
                if b.recv(0.05) is not None:
                    answer()
        helper = threading.Thread(target=echo, daemon=True)
        helper.start()
    elif kind == "notifier":
        notifier = can.Notifier(b, [answer], timeout=0.05)
    lat = []
    ns = time.perf_counter_ns
    a_send, a_recv, b_recv = a.send, a.recv, b.recv
    try:
        for _ in range(n):
            t0 = ns()
            for f in out:
                a_send(f)
            if kind == "inline":
                while b_recv(0.0) is not None:
                    answer()
            for _ in range(back_k):
                if a_recv(1.0) is None:
                    raise RuntimeError(f"raw echo ({kind}): a frame did not come back")
            lat.append(ns() - t0)
    finally:
        stop.set()
        if helper is not None:
            helper.join(2.0)
        if notifier is not None:
            notifier.stop()
        a.shutdown()
        b.shutdown()
    return lat


def case2_parts(sc):
    spec = sc.controller("ftc")
    cfg = sc.isolation
    iso = Isolator(spec.model, sc.eval_start_s, cfg.wheel_threshold_radps,
                   cfg.torque_threshold_nm, cfg.hold_s, cfg.ratio, cfg.torque_rel_threshold)
    return Controller(spec, sc.trajectory, sc.dt_s), iso, build_metrics(sc)


def lockstep_ticks(sc, n: int, plant: str, inline: bool, stock_bus: bool = False
                   ) -> tuple[list[int], dict]:
    fast = faultbus.virtual_bus
    if stock_bus:  # the link and its node open python-can's own VirtualBus
        faultbus.virtual_bus = lambda channel, **kw: VirtualBus(channel=channel, **kw)
    try:
        link = CanLink(sc.robot, sc.initial, sc.dt_s, plant=plant, inline_node=inline,
                       channel=f"bench-ls-{uuid.uuid4().hex[:8]}")
    finally:
        faultbus.virtual_bus = fast
    ctrl, iso, met = case2_parts(sc)
    stamps: list[int] = []
    ns = time.perf_counter_ns
    res = run_lockstep(link, ctrl, sc.faults, sc.dt_s, n * sc.dt_s, met, isolator=iso,
                       on_tick=lambda k, t: stamps.append(ns()))
    assert res.completed, res.stop_reason
    st = link.stats()
    return [b - a for a, b in zip(stamps, stamps[1:])], st


def can_wall(sc, n: int) -> dict:
    link = CanLink(sc.robot, sc.initial, sc.dt_s, plant="reference", mode="wall",
                   channel=f"bench-wall-{uuid.uuid4().hex[:8]}", latency_samples=MAX_TICKS + 10)
    ctrl, iso, met = case2_parts(sc)
    res = run_realtime(link, ctrl, sc.faults, sc.dt_s, n * sc.dt_s, met, isolator=iso,
                       handle_signals=False, watchdog_timeout_s=1.0)
    st = link.stats()
    lat = [x / 1e3 for x in link.latency_ns]
    return {"latency_p50_us": median(lat), "latency_p99_us": pct(lat, 0.99),
            "frames_lost": st["lost"], "incomplete": st["incomplete"], "ticks": res.ticks,
            "completed": res.completed, "timing": res.timing,
            "bus_load_percent": link.bus_load()["load_percent"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=2000,
                    help=f"samples per figure and round (default 2000, 100..{MAX_TICKS})")
    ap.add_argument("--rounds", type=int, default=7, help="rounds (default 7, at most 40)")
    ap.add_argument("--plant", choices=("fmu", "reference"), default="fmu",
                    help="what the simulated node serves in lockstep (default fmu, as compare)")
    ap.add_argument("--wall-ticks", type=int, default=5000,
                    help=f"ticks of the 1 kHz wall loop (default 5000, 0 to skip, <= {MAX_TICKS})")
    ap.add_argument("--json", help="write every per-round figure to this file")
    args = ap.parse_args(argv)
    if not 100 <= args.ticks <= MAX_TICKS:
        ap.error(f"--ticks: must be within 100..{MAX_TICKS}, got {args.ticks}")
    if not 1 <= args.rounds <= 40:
        ap.error(f"--rounds: must be within 1..40, got {args.rounds}")
    if not 0 <= args.wall_ticks <= MAX_TICKS:
        ap.error(f"--wall-ticks: must be within 0..{MAX_TICKS}, got {args.wall_ticks}")
    n = args.ticks
    sc = load_scenario(resolve_scenario("case2"))
    print(machine_state("before: "))
    print(f"python-can {can.__version__}, virtual interface; lockstep plant={args.plant}")
    rounds = Rounds()
    frames_per_tick = []
    lockstep_ticks(sc, 300, args.plant, True)  # warm-up (the FMU built and loaded once)
    kinds = ("thread", "notifier", "inline")
    for r in range(args.rounds):
        parts = [(f"raw_{k}", lambda k=k: raw_echo(k, n)) for k in kinds]
        parts += [(f"raw24_{k}", lambda k=k: raw_echo(k, n, 2, 4)) for k in kinds]
        parts += [("lockstep_inline", lambda: lockstep_ticks(sc, n, args.plant, True)),
                  ("lockstep_thread", lambda: lockstep_ticks(sc, n, args.plant, False)),
                  ("lockstep_stock", lambda: lockstep_ticks(sc, n, args.plant, True, True))]
        if r % 2:
            parts.reverse()
        for name, fn in parts:
            out = fn()
            if isinstance(out, tuple):
                out, st = out
                frames_per_tick.append((st["tx"] + st["rx"]) / n)
            rounds.add(name, median(out) / 1e3)
            rounds.add(f"{name}.mean", sum(out) / len(out) / 1e3)
        d = rounds.data
        base = min(d[f"raw_{k}"][-1] for k in kinds)
        base_mean = min(d[f"raw_{k}.mean"][-1] for k in kinds)
        rounds.add("baseline", base)
        rounds.add("baseline.mean", base_mean)
        for mode in ("thread", "inline", "stock"):
            ls = d[f"lockstep_{mode}"][-1]
            rounds.add(f"ratio_{mode}", ls / base)
            rounds.add(f"ratio_{mode}.mean", d[f"lockstep_{mode}.mean"][-1] / base_mean)
            rounds.add(f"ratio_{mode}_vs_raw_thread", ls / d["raw_thread"][-1])
            rounds.add(f"ratio_{mode}_vs_raw24", ls / min(d[f"raw24_{k}"][-1] for k in kinds))
        rounds.add("inline_over_thread", d["lockstep_inline"][-1] / d["lockstep_thread"][-1])
        rounds.add("inline_over_thread.mean",
                   d["lockstep_inline.mean"][-1] / d["lockstep_thread.mean"][-1])
        rounds.add("fast_over_stock", d["lockstep_inline"][-1] / d["lockstep_stock"][-1])
        print(f"round {r + 1}/{args.rounds} done ({machine_state()})", flush=True)
    print(f"\n{n} samples per figure per round; the median of each round, then best / median "
          f"of the rounds")
    rounds.table([("raw_thread", "raw echo 1+1 frame, thread blocked in recv"),
                  ("raw_notifier", "raw echo 1+1 frame, can.Notifier listener"),
                  ("raw_inline", "raw echo 1+1 frame, inline (caller's thread)"),
                  ("baseline", "baseline: fastest of the three, per round"),
                  ("raw24_thread", "raw 2 out + 4 back, thread"),
                  ("raw24_notifier", "raw 2 out + 4 back, notifier"),
                  ("raw24_inline", "raw 2 out + 4 back, inline"),
                  ("lockstep_inline", "CAN lockstep case 2, per tick, inline node (default)"),
                  ("lockstep_thread", "CAN lockstep case 2, per tick, node thread"),
                  ("lockstep_stock", "CAN lockstep, inline, python-can's own VirtualBus"),
                  ("baseline.mean", "baseline, mean instead of median"),
                  ("lockstep_inline.mean", "lockstep, inline node, mean per tick"),
                  ("lockstep_thread.mean", "lockstep, node thread, mean per tick")], "us")
    print("(a mean per tick is a run's wall time per tick: it includes the scheduler's "
          "preemptions, which a loop that never sleeps (inline) gets more of on a busy machine)")
    print()
    rounds.table([("ratio_inline", "lockstep (default, inline) / baseline (aim <= 1.5)"),
                  ("ratio_inline.mean", "  the same with means"),
                  ("ratio_inline_vs_raw_thread", "lockstep (default) / raw thread echo"),
                  ("ratio_inline_vs_raw24", "lockstep (default) / fastest raw 2+4"),
                  ("ratio_thread", "lockstep (node thread) / baseline"),
                  ("ratio_thread.mean", "  the same with means"),
                  ("ratio_thread_vs_raw24", "lockstep (node thread) / fastest raw 2+4"),
                  ("ratio_stock", "lockstep (inline, stock bus) / baseline"),
                  ("inline_over_thread", "lockstep inline / node thread, medians"),
                  ("inline_over_thread.mean", "lockstep inline / node thread, means"),
                  ("fast_over_stock", "lockstep inline: FastVirtualBus / stock VirtualBus")], "x")
    print(f"frames per lockstep tick (both directions): {median(frames_per_tick):.2f}")
    wall = None
    if args.wall_ticks:
        wall = can_wall(sc, args.wall_ticks)
        tm = wall["timing"]
        print(f"\nwall loop, 1 kHz, {wall['ticks']} ticks (node thread, reference plant): "
              f"command->feedback p50 {wall['latency_p50_us']:.0f} us, p99 "
              f"{wall['latency_p99_us']:.0f} us; frames lost {wall['frames_lost']}, incomplete "
              f"sets {wall['incomplete']}; missed deadlines {tm['missed_deadlines']} "
              f"({100 * tm['missed_rate']:.2f} %); bus load {wall['bus_load_percent']:.1f} %")
    print(machine_state("after:  "))
    if args.json:
        Path(args.json).write_text(json.dumps({"rounds": rounds.data, "wall": wall,
                                               "frames_per_tick": frames_per_tick}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
