"""Per-tick compute time of each controller and the wall time of a whole case 2 run.

    .venv/bin/python benchmarks/bench_core.py [--repeat 3]

Per tick: ``controller.update`` timed with perf_counter_ns around each call over a whole
case 2 run (40 000 ticks at 1 kHz) on the reference plant; printed beside the baseline of
the same timer around an empty call, measured in the same run. Whole run: the wall time
of ``wmr_hil.run.runner.run_scenario`` (no recording) against the simulated duration.
Aims (issue 2): ftc <= 10 us/tick median; case 2 (40 s simulated) < 1 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(ROOT / "benchmarks"))

from benchutil import Rounds, machine_state, median  # noqa: E402

from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.control.controllers import Controller  # noqa: E402
from wmr_hil.seam.reference import ReferencePlantLink  # noqa: E402
from wmr_hil.run.runner import run_scenario  # noqa: E402


#: the Controller methods compared per tick (the first is the baseline of the ratios)
COMPARE = ("update",)


def pct(xs: list[int], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] / 1e3


def per_tick(sc, name: str, method: str = "update") -> tuple[float, float, float, float]:
    """(median, p99) of controller.update and (median, p99) of the plant step, in us.
    ``method``: the Controller method timed (``update``, or another one to compare)."""
    link = ReferencePlantLink(sc.robot, sc.initial, sc.rk4_step_s)
    ctrl = Controller(sc.controller(name), sc.trajectory, sc.dt_s)
    update = getattr(ctrl, method)
    dt = sc.dt_s
    m = link.start()
    n = int(round(sc.duration_s / dt))
    ctl_ns, plant_ns = [0] * n, [0] * n
    clock = time.perf_counter_ns
    entries = [f.magnitude() for f in sc.faults if f.category == "plant"]
    for k in range(n):
        t = k * dt
        t0 = clock()
        tl, tr = update(m, t, dt)
        t1 = clock()
        for e in entries:
            link.set_plant_input(e.channel, e.value_at(t))
        t2 = clock()
        m = link.exchange(tl, tr, dt)
        t3 = clock()
        ctl_ns[k] = t1 - t0
        plant_ns[k] = t3 - t2
    return pct(ctl_ns, 0.5), pct(ctl_ns, 0.99), pct(plant_ns, 0.5), pct(plant_ns, 0.99)


def timer_baseline(n: int = 40000) -> tuple[float, float]:
    def empty(a, b, c):
        return a

    clock = time.perf_counter_ns
    xs = [0] * n
    for k in range(n):
        t0 = clock()
        empty(k, 0.0, 0.0)
        xs[k] = clock() - t0
    return pct(xs, 0.5), pct(xs, 0.99)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="whole-run repetitions (best is kept)")
    ap.add_argument("--rounds", type=int, default=5,
                    help="alternating rounds of the per-tick comparison of Controller methods")
    ap.add_argument("--compare", default=",".join(COMPARE),
                    help="Controller methods timed per tick in alternating rounds (comma list; "
                         "those the class lacks are skipped)")
    args = ap.parse_args()
    sc = load_scenario(ROOT / "configs/scenarios/case2.toml")
    b50, b99 = timer_baseline()
    print(f"machine noise: 2-core shared VM; figures are best/median of runs here\n")
    print(f"{'per tick [us]':<28}{'median':>9}{'p99':>9}")
    print(f"{'baseline: timer + empty call':<28}{b50:>9.2f}{b99:>9.2f}")
    plant = None
    for name in ("pid", "ipid", "ftc"):
        c50, c99, p50, p99 = per_tick(sc, name)
        plant = (p50, p99)
        print(f"{'controller ' + name:<28}{c50:>9.2f}{c99:>9.2f}")
    print(f"{'reference plant RK4 step':<28}{plant[0]:>9.2f}{plant[1]:>9.2f}")
    methods = [x for x in args.compare.split(",") if x and hasattr(Controller, x)]
    if len(methods) > 1 and args.rounds > 0:
        rounds = Rounds()
        for _ in range(args.rounds):
            for name in ("pid", "ipid", "ftc"):
                for meth in methods:
                    rounds.add(f"{name} {meth}", per_tick(sc, name, meth)[0])
        print(f"\nper-tick median of each round, methods alternating, {machine_state()}:")
        rounds.table([(f"{n} {m}", f"controller {n} Controller.{m}")
                      for n in ("pid", "ipid", "ftc") for m in methods])
        for name in ("pid", "ipid", "ftc"):
            for meth in methods[1:]:
                ratio = median(rounds.data[f"{name} {meth}"]) / median(rounds.data[f"{name} {methods[0]}"])
                print(f"  {name}: {meth} / {methods[0]} = {ratio:.3f} (medians over the rounds)")
    print(f"\nwhole case 2 run, {sc.duration_s:.0f} s simulated at {1 / sc.dt_s:.0f} Hz "
          f"({int(round(sc.duration_s / sc.dt_s))} ticks), reference plant, no recording:")
    print(f"{'controller':<12}{'best [s]':>10}{'median [s]':>12}{'x real time':>13}")
    for name in ("pid", "ipid", "ftc"):
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            run_scenario(sc, name, "reference")
            walls.append(time.perf_counter() - t0)
        best = min(walls)
        print(f"{name:<12}{best:>10.3f}{statistics.median(walls):>12.3f}{sc.duration_s / best:>13.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
