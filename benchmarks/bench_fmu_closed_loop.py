"""Closed-loop case 2 on the FMU plant against fmpy's own input-driven loop, in one run.

    .venv/bin/python benchmarks/bench_fmu_closed_loop.py [--fmi 2.0 3.0] [--rounds 5]
                                                         [--steps 40000] [--no-record] [--json FILE]

For each FMI version, each round (the order alternates between rounds) measures, in
microseconds per 1 ms step:
  - ``fmpy.simulate_fmu`` driving the same FMU open-loop from an input table of the same
    number of steps (fmpy's own loop: what a plain co-simulation costs; the baseline);
  - the closed loop ``wmr_hil.run.runner.run_scenario(case2, <controller>, plant=fmu)`` for
    ``pid`` and ``ftc``: controller (and observer), fault layer driving the plant channels,
    metrics, isolation, the FMU exchange, as ``wmr-hil compare`` runs it;
  - the same on the plain paths the fast ones stand in for (``Circle.sample``,
    ``FmuExchange.exchange_prototyped``: the code before them, the same results), so the
    fast paths' gain is a same-run ratio too;
  - the same with ``--record`` (a CSV row per tick), unless ``--no-record``.
The ratios (closed loop / fmpy, formed per round) against the aims of issue 14:
``ftc`` <= 0.8 and ``pid`` <= 0.6; and fast / plain paths.

Then, once per FMI version and controller, where the time goes: the same run with each part
timed from outside (class-level wrappers around ``Controller.update``, the fault layer's
``begin_tick``/``command``/``deliver``, ``MetricsAccumulator.add``, ``Isolator.add``,
``Recorder.write``, the link's ``exchange``), each wrapper's own cost (measured) taken off.
"rest of the loop" is the unwrapped run's total minus those parts. Also printed: the raw
ctypes exchange (set 2 reals, doStep, get 8), the floor of any loop on this FMU.
Bounded: about 5 s per round and FMI version at the defaults (well under two minutes).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_fmu_openloop import bench_fmpy_openloop, bench_raw_ctypes  # noqa: E402
from benchutil import Rounds, machine_state  # noqa: E402

from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.resources import resolve_scenario  # noqa: E402
from wmr_hil.run.runner import run_scenario  # noqa: E402

PLANT_CONFIG = {"2.0": "wmr_plant_fmi2", "3.0": "wmr_plant_fmi3"}


@contextlib.contextmanager
def plain_paths():
    """The tick's plain code in place of its fast paths: ``Circle.sample`` for the
    circle's ``sampler`` and ``FmuExchange.exchange_prototyped`` (prototyped ctypes
    calls): the code before the fast paths, same results (tests/run/test_tick_fastpath.py)."""
    from wmr_hil.bridges.fmu.exchange import FmuExchange
    from wmr_hil.control.trajectories import Circle
    saved = Circle.sampler, FmuExchange.exchange
    Circle.sampler, FmuExchange.exchange = (lambda self: self.sample), FmuExchange.exchange_prototyped
    try:
        yield
    finally:
        Circle.sampler, FmuExchange.exchange = saved


def closed_loop_us(sc, fmi: str, controller: str, steps: int, record: bool,
                   plain: bool = False) -> float:
    opts = {"plant_config": PLANT_CONFIG[fmi]}
    with tempfile.TemporaryDirectory() as tmp, plain_paths() if plain else contextlib.nullcontext():
        t0 = time.perf_counter()
        res = run_scenario(sc, controller, "fmu", opts, tmp if record else None,
                           duration_s=steps * sc.dt_s)
        us = (time.perf_counter() - t0) / steps * 1e6
    assert res.completed and res.ticks == steps, res.stop_reason
    return us


class Probe:
    """Class-level timing wrappers; ``ns[key]``/``calls[key]`` accumulate."""

    def __init__(self) -> None:
        self.ns: dict[str, int] = {}
        self.calls: dict[str, int] = {}
        self._undo: list[tuple[type, str, object]] = []

    def wrap(self, cls: type, name: str, key: str) -> None:
        orig = cls.__dict__[name]
        ns, calls, pc = self.ns, self.calls, time.perf_counter_ns
        ns.setdefault(key, 0)
        calls.setdefault(key, 0)

        def timed(*a, **k):
            t0 = pc()
            r = orig(*a, **k)
            ns[key] += pc() - t0
            calls[key] += 1
            return r

        setattr(cls, name, timed)
        self._undo.append((cls, name, orig))

    def restore(self) -> None:
        for cls, name, orig in reversed(self._undo):
            setattr(cls, name, orig)
        self._undo.clear()


def wrapper_cost_ns(n: int = 200_000) -> tuple[float, float]:
    """A wrapper's cost on a method that does nothing: ``(inside, whole)`` ns per call.
    ``inside`` is what its own timer sees of it (taken off each part), ``whole`` what it
    adds to the run (taken off the run's total)."""
    class C:
        def f(self, x):
            return x
    c = C()
    best_in = best_all = float("inf")
    for _ in range(3):
        t0 = time.perf_counter_ns()
        for i in range(n):
            c.f(i)
        bare = (time.perf_counter_ns() - t0) / n
        p = Probe()
        p.wrap(C, "f", "f")
        t0 = time.perf_counter_ns()
        for i in range(n):
            c.f(i)
        wrapped = (time.perf_counter_ns() - t0) / n
        p.restore()
        best_in = min(best_in, p.ns["f"] / n - bare)
        best_all = min(best_all, wrapped - bare)
    return max(0.0, best_in), max(0.0, best_all)


def breakdown(sc, fmi: str, controller: str, steps: int, record: bool,
              wrap: tuple[float, float]) -> list[tuple[str, float]]:
    """Each part's own cost per tick in one run with every part wrapped (see the module
    doc); "rest of the loop" is that run's total less the parts and the wrappers."""
    from wmr_hil.bridges.fmu import FmuLink
    from wmr_hil.control.controllers import Controller
    from wmr_hil.seam.faults import FaultLayer
    from wmr_hil.sensing.isolation import Isolator
    from wmr_hil.control.metrics import MetricsAccumulator
    from wmr_hil.run.recording import Recorder
    w_in, w_all = wrap
    exch_cls = next(c for c in FmuLink.__mro__ if "exchange" in c.__dict__)
    targets = [(Controller, "update", "controller"), (FaultLayer, "begin_tick", "faults"),
               (FaultLayer, "command", "faults"), (FaultLayer, "deliver", "faults"),
               (MetricsAccumulator, "add", "metrics"), (Isolator, "add", "isolation"),
               (Recorder, "write", "recording"), (exch_cls, "exchange", "fmu_exchange")]
    p = Probe()
    for cls, name, key in targets:
        p.wrap(cls, name, key)
    try:
        total = closed_loop_us(sc, fmi, controller, steps, record)
    finally:
        p.restore()
    per_tick = {k: (p.ns[k] - w_in * p.calls[k]) / steps / 1e3 for k in p.ns}
    # deliver calls the link's exchange: the fault layer's own share excludes it (and the
    # whole of the exchange's wrapper, which runs inside deliver's timer)
    per_tick["faults"] -= per_tick["fmu_exchange"] + (w_all - w_in) * p.calls["fmu_exchange"] / steps / 1e3
    wrappers = w_all * sum(p.calls.values()) / steps / 1e3
    rows = [("controller", per_tick["controller"]), ("FMU exchange", per_tick["fmu_exchange"]),
            ("fault layer", per_tick["faults"]), ("metrics", per_tick["metrics"]),
            ("isolation", per_tick["isolation"])]
    if record:
        rows.append(("recording", per_tick["recording"]))
    rows.append(("rest of the loop", total - wrappers - sum(v for _, v in rows)))
    rows.append(("total (this run, wrappers off)", total - wrappers))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fmi", nargs="+", default=["2.0", "3.0"], choices=("2.0", "3.0"))
    ap.add_argument("--rounds", type=int, default=5, help="rounds (default 5, at most 30)")
    ap.add_argument("--steps", type=int, default=40000,
                    help="steps of 1 ms per run (default 40000: the whole case 2)")
    ap.add_argument("--no-record", action="store_true", help="skip the recording-on runs")
    ap.add_argument("--json", help="write every per-round figure to this file")
    args = ap.parse_args(argv)
    if not 1 <= args.rounds <= 30:
        ap.error(f"--rounds: must be within 1..30, got {args.rounds}")
    if not 1000 <= args.steps <= 40000:
        ap.error(f"--steps: must be within 1000..40000, got {args.steps}")
    sc = load_scenario(resolve_scenario("case2"))
    n = args.steps
    print(machine_state("before: "))
    wrap = wrapper_cost_ns()
    out: dict[str, dict] = {}
    for fmi in args.fmi:
        rounds = Rounds()
        closed_loop_us(sc, fmi, "ftc", 2000, False)  # warm-up: the FMU built and loaded
        parts = [("fmpy", lambda: bench_fmpy_openloop(n, fmi)),
                 ("pid", lambda: closed_loop_us(sc, fmi, "pid", n, False)),
                 ("ftc", lambda: closed_loop_us(sc, fmi, "ftc", n, False)),
                 ("pid_plain", lambda: closed_loop_us(sc, fmi, "pid", n, False, plain=True)),
                 ("ftc_plain", lambda: closed_loop_us(sc, fmi, "ftc", n, False, plain=True))]
        if not args.no_record:
            parts += [("pid_rec", lambda: closed_loop_us(sc, fmi, "pid", n, True)),
                      ("ftc_rec", lambda: closed_loop_us(sc, fmi, "ftc", n, True))]
        for r in range(args.rounds):
            for name, fn in (parts if r % 2 == 0 else parts[::-1]):
                rounds.add(name, fn())
            d = rounds.data
            for name in [p for p, _ in parts if p != "fmpy"]:
                rounds.add(f"ratio_{name}", d[name][-1] / d["fmpy"][-1])
            for name in ("pid", "ftc"):
                rounds.add(f"fast_{name}", d[name][-1] / d[f"{name}_plain"][-1])
        raw = bench_raw_ctypes(n, fmi)
        print(f"\nFMI {fmi}: case 2, {n} steps of 1 ms per run; best / median of "
              f"{args.rounds} rounds ({machine_state()})")
        rows = [("fmpy", "fmpy.simulate_fmu, input table (baseline)"),
                ("pid", "closed loop pid + FMU"), ("ftc", "closed loop ftc + FMU"),
                ("pid_plain", "pid + FMU, plain paths (code before)"),
                ("ftc_plain", "ftc + FMU, plain paths (code before)"),
                ("pid_rec", "closed loop pid + FMU, recording"),
                ("ftc_rec", "closed loop ftc + FMU, recording")]
        rounds.table(rows, "us/step")
        print(f"{'raw ctypes exchange (floor)':<44}{raw:>10.2f}")
        rounds.table([("ratio_pid", "pid / fmpy (aim <= 0.6)"),
                      ("ratio_ftc", "ftc / fmpy (aim <= 0.8)"),
                      ("ratio_pid_plain", "pid plain paths / fmpy"),
                      ("ratio_ftc_plain", "ftc plain paths / fmpy"),
                      ("fast_pid", "pid fast / plain paths"),
                      ("fast_ftc", "ftc fast / plain paths"),
                      ("ratio_pid_rec", "pid recording / fmpy"),
                      ("ratio_ftc_rec", "ftc recording / fmpy")], "x")
        out[fmi] = {"rounds": rounds.data, "raw_ctypes_us": raw, "parts": {}}
        print(f"per tick, where the time goes, us (wrappers' cost {wrap[0]:.0f} ns per call "
              f"inside, {wrap[1]:.0f} ns in all, taken off):")
        for ctrl in ("pid", "ftc"):
            for record in ((False, True) if not args.no_record else (False,)):
                key = f"{ctrl}_rec" if record else ctrl
                rows = breakdown(sc, fmi, ctrl, n, record, wrap)
                out[fmi]["parts"][key] = rows
                print(f"  {key}: " + ", ".join(f"{label} {v:.2f}" for label, v in rows))
    print(machine_state("after:  "))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
