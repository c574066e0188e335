"""Cost of the fault layer per tick: no fault, and five active, beside the bare link.

    .venv/bin/python benchmarks/bench_faults.py [--ticks 40000] [--repeat 5]

Each configuration drives the reference plant open-loop for ``--ticks`` ticks
(``begin_tick`` + ``exchange``); the layer's cost is the difference to the bare
``ReferencePlantLink.exchange`` loop measured in the same run. Aim (issue 7): under 2 us
with no fault active.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wmr_hil.seam.faults import FaultLayer, FaultSpec  # noqa: E402
from wmr_hil.control.params import InitialState, RobotParams  # noqa: E402
from wmr_hil.seam.reference import ReferencePlantLink  # noqa: E402

DT = 1e-3
ROBOT = RobotParams()

FIVE = [
    FaultSpec("tau_left", "loss_of_effectiveness", value=0.5),
    FaultSpec("wheel_right_radps", "bias", value=0.2),
    FaultSpec("v_mps", "noise", value=0.01, seed=1),
    FaultSpec("bus", "loss", probability=0.05, seed=2),
    FaultSpec("v_loss_frac", "plant", profile="sinusoid", amplitude=0.25, omega_radps=1.0),
]
#: the same five, scheduled after the run: present but never active
LATER = [FaultSpec(**{**f.__dict__, "start_s": 1e6}) for f in FIVE]


def per_tick_us(n: int, faults: list | None) -> float:
    link = ReferencePlantLink(ROBOT, InitialState(v_mps=1.0, omega_radps=0.3))
    if faults is None:
        link.start()
        ex = link.exchange
        t0 = time.perf_counter_ns()
        for k in range(n):
            ex(0.1, -0.1, DT)
        return (time.perf_counter_ns() - t0) / n / 1e3
    layer = FaultLayer(link, faults, DT, ROBOT)
    layer.start()
    begin, ex = layer.begin_tick, layer.exchange
    t0 = time.perf_counter_ns()
    for k in range(n):
        begin(k * DT)
        ex(0.1, -0.1, DT)
    return (time.perf_counter_ns() - t0) / n / 1e3


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=40000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    cases = [("bare link (baseline)", None), ("layer, no fault", []),
             ("layer, five scheduled, none active", LATER), ("layer, five active", FIVE)]
    res = {name: [] for name, _ in cases}
    for _ in range(args.repeat):  # interleaved, so drift in machine load hits all alike
        for name, faults in cases:
            res[name].append(per_tick_us(args.ticks, faults))
    base = min(res["bare link (baseline)"])
    print(f"{args.ticks} ticks x {args.repeat}, best (median) us per tick; shared 2-core VM")
    print(f"{'':<38}{'per tick':>10}{'median':>9}{'layer cost':>12}")
    for name, _ in cases:
        b = min(res[name])
        print(f"{name:<38}{b:>10.2f}{statistics.median(res[name]):>9.2f}"
              f"{(b - base if name != 'bare link (baseline)' else 0.0):>12.2f}")
    print("\nactive: tau_left loss of effectiveness, wheel_right encoder bias, v noise, "
          "5 % sample loss, plant v_loss_frac sinusoid")
    return 0


if __name__ == "__main__":
    sys.exit(main())
