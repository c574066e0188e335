"""zenoh: the loop over a zenoh plant node against a raw ping-pong between the same two
processes, for zenoh's default transport and for its low-latency one, in the same run.

    .venv/bin/python benchmarks/bench_zenoh.py [--ticks 1000] [--rounds 12] [--plant fmu|reference]
                                               [--no-shm] [--json FILE]

Two link + node-process pairs on loopback (multicast and gossip scouting off), one per
transport, made from the project's session file (configs/zenoh/session.json5) with only
``transport.unicast.lowlatency`` and ``transport.unicast.qos.enabled`` changed:
  - ``qos``: zenoh's default (QoS on, the universal transport, batching on a tx thread);
  - ``lowlatency``: ``lowlatency: true`` with QoS off (the project's default since issue 14).

Each round runs, for each pair in turn (the order alternates between rounds), first 1, 2
and 5 for both pairs, then 3 and 4 for both pairs:
  1. raw round trip, back to back: ``link.ping()`` puts 35 bytes (a SYNC's size) on
     ``wmr/<robot>/diag/pong``; the node's callback echoes the payload untouched; the
     link's callback wakes the caller. No decode, no plant: the transport alone.
  2. lockstep loop (virtual time, as ``wmr-hil compare --plant zenoh`` runs it): case 2,
     ``ftc``, fault layer, metrics and isolation; one tick = controller + SYNC -> plant
     step -> STATE. Per tick = the median gap between consecutive ticks.
  3. raw round trip paced at 1 kHz (sleep to an absolute deadline, then ping): both
     processes wake from idle as in a 1 kHz loop.
  4. wall loop: ``run_realtime`` at 1 kHz, the same case 2 run; timed around every
     ``exchange`` (SYNC -> STATE).
  5. (``lowlatency`` pair, unless ``--no-shm``) raw round trip with the 35 bytes in a
     zenoh shared-memory buffer (``zenoh.shm.ShmProvider``), back to back.
Ratios (aims of issue 14): wall loop / paced raw <= 1.2; lockstep tick / back-to-back
raw <= 1.2; and lowlatency / qos for every figure. Each figure is a median over
``--ticks`` samples in one round; the table gives the best and the median over rounds,
and each ratio is formed within a round (from figures taken one right after the other)
before its best and median are taken. Bounded: about 2.5 s per pair and round at the
defaults (about a minute in all, plus the two node processes' start).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from benchutil import Rounds, machine_state, median, pct  # noqa: E402

from wmr_hil.bridges.zenoh import ZenohLink, session_config  # noqa: E402
from wmr_hil.run.clock import WallClock  # noqa: E402
from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.control.controllers import Controller  # noqa: E402
from wmr_hil.sensing.isolation import Isolator  # noqa: E402
from wmr_hil.run.loop import run_lockstep, run_realtime  # noqa: E402
from wmr_hil.resources import resolve_scenario  # noqa: E402
from wmr_hil.run.runner import build_metrics  # noqa: E402

DT = 1e-3
PERIOD_NS = 1_000_000
MAX_TICKS = 20_000


def transport_file(folder: Path, name: str, lowlatency: bool) -> Path:
    """The project's session file with only the transport choice changed."""
    cfg = session_config()
    cfg.insert_json5("transport/unicast/lowlatency", json.dumps(lowlatency))
    cfg.insert_json5("transport/unicast/qos/enabled", json.dumps(not lowlatency))
    path = folder / f"{name}.json5"
    path.write_text(str(cfg), encoding="utf-8")
    return path


class Pair:
    """One link and its node process; kept open across runs (the loop's shutdown is
    deferred to :meth:`close`)."""

    def __init__(self, name: str, path: Path, plant: str):
        self.name = name
        self.link = ZenohLink(dt_s=DT, mode="lockstep", node="process", plant=plant,
                              session_config=path, robot_id=name, connect_timeout_s=30.0)
        self._close = self.link._shutdown
        self.link._shutdown = lambda: None  # type: ignore[method-assign]

    def reopen(self) -> ZenohLink:
        self.link._is_shutdown = False
        return self.link

    def close(self) -> None:
        self._close()


def raw(link: ZenohLink, n: int, paced: bool, payload_fn=None) -> list[int]:
    out = []
    ns = time.perf_counter_ns
    clock = WallClock()
    deadline = clock.now_ns()
    ping = link.ping
    try:
        for _ in range(n):
            if paced:
                deadline += PERIOD_NS
                clock.sleep_until(deadline)
            p = payload_fn() if payload_fn is not None else bytes(35)
            t0 = ns()
            ping(p)
            out.append(ns() - t0)
    finally:
        clock.restore()
    return out


def case2_parts(sc):
    spec = sc.controller("ftc")
    ctrl = Controller(spec, sc.trajectory, sc.dt_s)
    cfg = sc.isolation
    iso = Isolator(spec.model, sc.eval_start_s, cfg.wheel_threshold_radps,
                   cfg.torque_threshold_nm, cfg.hold_s, cfg.ratio, cfg.torque_rel_threshold)
    return ctrl, iso, build_metrics(sc)


def lockstep_ticks(pair: Pair, sc, n: int) -> list[int]:
    stamps: list[int] = []
    ns = time.perf_counter_ns
    ctrl, iso, met = case2_parts(sc)
    res = run_lockstep(pair.reopen(), ctrl, sc.faults, sc.dt_s, n * sc.dt_s, met, isolator=iso,
                       on_tick=lambda k, t: stamps.append(ns()))
    assert res.completed, res.stop_reason
    return [b - a for a, b in zip(stamps, stamps[1:])]


def wall_exchanges(pair: Pair, sc, n: int) -> tuple[list[int], dict]:
    link = pair.reopen()
    rtt: list[int] = []
    inner = link.exchange
    ns = time.perf_counter_ns

    def timed(tl: float, tr: float, h: float):
        t0 = ns()
        m = inner(tl, tr, h)
        rtt.append(ns() - t0)
        return m

    link.exchange = timed  # type: ignore[method-assign]
    try:
        ctrl, iso, met = case2_parts(sc)
        res = run_realtime(link, ctrl, sc.faults, sc.dt_s, n * sc.dt_s, met, isolator=iso,
                           clock=WallClock(), handle_signals=False, watchdog_timeout_s=1.0)
    finally:
        del link.exchange
    assert res.completed, res.stop_reason
    return rtt, res.timing or {}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ticks", type=int, default=1000,
                    help=f"samples per figure and round (default 1000, at most {MAX_TICKS})")
    ap.add_argument("--rounds", type=int, default=12, help="rounds (default 12, at most 40)")
    ap.add_argument("--plant", choices=("fmu", "reference"), default="fmu",
                    help="the plant the node serves (default fmu, as compare --plant zenoh)")
    ap.add_argument("--no-shm", action="store_true", help="skip the shared-memory round trip")
    ap.add_argument("--json", help="write every per-round figure to this file")
    args = ap.parse_args(argv)
    if not 100 <= args.ticks <= MAX_TICKS:
        ap.error(f"--ticks: must be within 100..{MAX_TICKS}, got {args.ticks}")
    if not 1 <= args.rounds <= 40:
        ap.error(f"--rounds: must be within 1..40, got {args.rounds}")
    n = args.ticks
    sc = load_scenario(resolve_scenario("case2"))
    print(machine_state("before: "))
    rounds = Rounds()
    extra: dict[str, list] = {"missed": [], "wall_p99_us": {}}
    with tempfile.TemporaryDirectory() as tmp:
        pairs = [Pair(name, transport_file(Path(tmp), name, ll), args.plant)
                 for name, ll in (("qos", False), ("lowlatency", True))]
        provider = None
        if not args.no_shm:
            try:
                import zenoh.shm as zshm
                provider = zshm.ShmProvider.default_backend(1 << 20)
            except Exception as exc:  # noqa: BLE001 - report, measure the rest
                print(f"shared memory: not available ({type(exc).__name__}: {exc})")
        zero = bytes(35)

        def shm_payload():
            buf = provider.alloc(35)
            buf[0:35] = zero
            return buf

        try:
            for p in pairs:  # warm-up: both nodes built their plant once, caches primed
                raw(p.link, 300, paced=False)
                lockstep_ticks(p, sc, 300)
            for r in range(args.rounds):
                order = pairs if r % 2 == 0 else pairs[::-1]
                # group A (short, back to back), then group B (paced, 1 kHz): each pair's
                # two figures of a ratio are taken one right after the other, and the two
                # transports one right after the other
                for p in order:
                    k = p.name
                    rounds.add(f"{k}.raw_b2b", median(raw(p.link, n, paced=False)) / 1e3)
                    rounds.add(f"{k}.lockstep_tick", median(lockstep_ticks(p, sc, n)) / 1e3)
                    if provider is not None and k == "lowlatency":
                        rounds.add(f"{k}.raw_b2b_shm",
                                   median(raw(p.link, n, paced=False, payload_fn=shm_payload)) / 1e3)
                for p in order:
                    k = p.name
                    rounds.add(f"{k}.raw_paced", median(raw(p.link, n, paced=True)) / 1e3)
                    rtt, tm = wall_exchanges(p, sc, n)
                    rounds.add(f"{k}.wall_exchange", median(rtt) / 1e3)
                    extra["wall_p99_us"].setdefault(k, []).append(pct(rtt, 0.99) / 1e3)
                    extra["missed"].append((k, tm.get("missed_deadlines")))
                d = rounds.data
                for p in pairs:
                    k = p.name
                    rounds.add(f"{k}.ratio_wall", d[f"{k}.wall_exchange"][-1] / d[f"{k}.raw_paced"][-1])
                    rounds.add(f"{k}.ratio_lockstep",
                               d[f"{k}.lockstep_tick"][-1] / d[f"{k}.raw_b2b"][-1])
                print(f"round {r + 1}/{args.rounds} done ({machine_state()})", flush=True)
        finally:
            for p in pairs:
                p.close()
    d = rounds.data
    for fig in ("raw_b2b", "lockstep_tick", "raw_paced", "wall_exchange"):
        d[f"ll_over_qos.{fig}"] = [a / b for a, b in zip(d[f"lowlatency.{fig}"], d[f"qos.{fig}"])]
    print(f"\nzenoh over loopback, node process serving plant={args.plant}, case 2 ftc; "
          f"{n} samples per figure per round; median per round, then best / median of rounds")
    for k in ("qos", "lowlatency"):
        print(f"\n[{k}]")
        rows = [(f"{k}.raw_b2b", "raw round trip, back to back"),
                (f"{k}.lockstep_tick", "lockstep loop, per tick"),
                (f"{k}.raw_paced", "raw round trip, paced at 1 kHz"),
                (f"{k}.wall_exchange", "wall loop (1 kHz), per exchange"),
                (f"{k}.raw_b2b_shm", "raw round trip, shared memory, b2b")]
        rounds.table(rows, "us")
        print(f"  wall exchange p99 per round: "
              f"{', '.join(f'{x:.0f}' for x in extra['wall_p99_us'][k])} us")
    print("\nratios (best / median of the per-round ratios)")
    rounds.table([("lowlatency.ratio_wall", "lowlatency: wall loop / paced raw (aim <= 1.2)"),
                  ("lowlatency.ratio_lockstep", "lowlatency: lockstep tick / b2b raw (aim <= 1.2)"),
                  ("qos.ratio_wall", "qos: wall loop / paced raw"),
                  ("qos.ratio_lockstep", "qos: lockstep tick / b2b raw"),
                  ("ll_over_qos.raw_b2b", "lowlatency / qos, raw b2b"),
                  ("ll_over_qos.lockstep_tick", "lowlatency / qos, lockstep tick"),
                  ("ll_over_qos.raw_paced", "lowlatency / qos, raw paced"),
                  ("ll_over_qos.wall_exchange", "lowlatency / qos, wall exchange")], "x")
    if "lowlatency.raw_b2b_shm" in d:
        shm = [a / b for a, b in zip(d["lowlatency.raw_b2b_shm"], d["lowlatency.raw_b2b"])]
        print(f"shared memory / plain bytes, raw b2b on lowlatency: best {min(shm):.2f}, "
              f"median {median(shm):.2f}")
    print(f"wall loops' missed deadlines per run: {extra['missed']}")
    print(machine_state("after:  "))
    if args.json:
        Path(args.json).write_text(json.dumps({"rounds": d, **extra}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
