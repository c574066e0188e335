"""Studies behind docs/sensing.md: the gap between ftc and the oracle, and the detection
delay against fault size. Each prints a markdown table.

    python -m wmr_hil.cli.studies oracle-gap [--scenario case2]
    python -m wmr_hil.cli.studies detection-delay [--sensors lidar] [--controller ftc_obs]
    python -m wmr_hil.cli.studies variants [--sensors lidar] [--seeds 5]
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from typing import Any

from wmr_hil.config.scenario import Scenario, load_scenario
from wmr_hil.seam.faults import FaultLayer, FaultSpec
from wmr_hil.run.loop import run_loop
from wmr_hil.seam.reference import ReferencePlantLink
from wmr_hil.resources import resolve_scenario
from wmr_hil.run.runner import build_metrics
from wmr_hil.run.sensing import build_controller, detection_result, sensor_model


def run_variant(sc: Scenario, spec: Any, duration_s: float | None = None,
                tweak: Any = None) -> Any:
    """One run of a controller spec (maybe not in the controllers file) on the reference
    plant; ``tweak(controller)`` may adjust the built controller first."""
    link = ReferencePlantLink(sc.robot, sc.initial, sc.rk4_step_s)
    layer = FaultLayer(link, sc.faults, sc.dt_s, spec.model, scenario=sc.name,
                       sensors=sensor_model(sc, spec))
    ctrl = build_controller(sc, spec, layer)
    if tweak is not None:
        tweak(ctrl)
    res = run_loop(link, ctrl, layer, sc.dt_s, duration_s or sc.duration_s, build_metrics(sc))
    detection_result(sc, ctrl, res)
    return res


def oracle_gap(sc: Scenario) -> list[tuple[str, float]]:
    """ftc against oracles that give up one advantage at a time (ideal sensing)."""
    oracle = sc.controller("oracle")
    k_fo = sc.controller("ftc").k_fo

    def lag(c):
        c.truth_lag_k = k_fo

    rows = [
        ("oracle: true fault and its rate in y_d', true mass and inertia", run_variant(sc, oracle)),
        ("oracle without the fault's rate in y_d' (ftc's structure)",
         run_variant(sc, replace(oracle, rate_feedforward=False))),
        (f"  ... and the true fault through the observer's own lag (k_FO = {k_fo:g})",
         run_variant(sc, replace(oracle, rate_feedforward=False), tweak=lag)),
        ("ftc (the paper's observer)", run_variant(sc, sc.controller("ftc"))),
        ("ftc_ekf (estimator fault states, rate in y_d')", run_variant(sc, sc.controller("ftc_ekf"))),
    ]
    key = "rmse_position_after_fault_m"
    return [(label, r.metrics[key]) for label, r in rows]


def with_fault(sc: Scenario, channel: str, size: float, ramp_in_s: float,
               onset_s: float = 8.0) -> Scenario:
    """``sc`` with its faults replaced by one velocity loss on ``channel``."""
    import copy
    out = copy.copy(sc)
    f = FaultSpec(channel, "plant", onset_s, math.inf, "step", value=size, ramp_in_s=ramp_in_s,
                  where="faults[0]")
    out.fault_list = [f]
    out.faults = list(sc.model_error) + [f]
    out.fault_onset_s = onset_s
    return out


def detection_delays(sc: Scenario, controller: str, sizes: list[float],
                     channels: tuple[str, ...] = ("v_loss_frac", "omega_loss_frac"),
                     ramps: tuple[float, ...] = (0.0, 2.0)) -> list[dict[str, Any]]:
    spec = sc.controller(controller)
    rows = []
    for ch in channels:
        for ramp in ramps:
            for size in sizes:
                v = with_fault(sc, ch, size, ramp)
                res = run_variant(v, spec, duration_s=min(sc.duration_s, 8.0 + ramp + 4.0))
                o = res.observer
                rows.append({"channel": ch, "ramp_in_s": ramp, "size": size,
                             "delay_s": o.get("detection_delay_s"),
                             "by": o.get("detected_by"),
                             "false_alarms": o.get("false_alarms")})
    return rows


def variants(sc: Scenario, seeds: int) -> list[tuple[str, float, float]]:
    """After-fault RMS of each controller, mean over seeds, and its ratio to the better
    of pid and ipid (the same estimated pose for all)."""
    names = [n for n in ("pid", "ipid", "ftc", "ftc_obs", "ftc_ekf", "oracle") if n in sc.controllers
             and (sc.estimator.fault_states or sc.controllers[n].source != "estimator")]
    sums = {n: [] for n in names}
    for k in range(seeds):
        s = __import__("copy").copy(sc)
        s.sensors = sc.sensors.with_seed(sc.sensors.seed + k)
        for n in names:
            sums[n].append(run_variant(s, sc.controller(n)).metrics["rmse_position_after_fault_m"])
    mean = {n: sum(v) / len(v) for n, v in sums.items()}
    base = min(mean.get("pid", math.inf), mean.get("ipid", math.inf))
    return [(n, mean[n], mean[n] / base) for n in names]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wmr_hil.cli.studies", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="study", required=True)
    p = sub.add_parser("oracle-gap", help="ftc against oracles that lose one advantage at a time")
    p.add_argument("--scenario", default="case2")
    p = sub.add_parser("detection-delay", help="detection delay against fault size")
    p.add_argument("--scenario", default="case2")
    p.add_argument("--sensors", default="lidar")
    p.add_argument("--controller", default="ftc_obs")
    p.add_argument("--sizes", default="0.02,0.05,0.1,0.2,0.3")
    p = sub.add_parser("variants", help="noise-robust variants over seeds")
    p.add_argument("--scenario", default="case2")
    p.add_argument("--sensors", default="lidar")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--no-fault-states", action="store_true",
                   help="the estimator without its fault states (the observer then works on a "
                        "pose-only EKF)")
    args = ap.parse_args(argv)
    sc = load_scenario(resolve_scenario(args.scenario))
    if args.study == "oracle-gap":
        print(f"{sc.name}, sensors {sc.sensors.name}, after-fault RMS position error [m]\n")
        rows = oracle_gap(sc)
        floor = rows[0][1]
        print("| controller | after fault [m] | x oracle |\n|---|---|---|")
        for label, v in rows:
            print(f"| {label} | {v:.3e} | {v / floor:.2f} |")
        return 0
    sc = sc.with_sensors(args.sensors)
    if args.study == "variants":
        if args.no_fault_states:
            sc.estimator = replace(sc.estimator, fault_states=False)
        print(f"{sc.name} with sensors {args.sensors}, estimator fault states "
              f"{'on' if sc.estimator.fault_states else 'off'}, mean of {args.seeds} seeds\n")
        print("| controller | after fault [m] | x better of pid, ipid |\n|---|---|---|")
        for n, v, r in variants(sc, args.seeds):
            print(f"| {n} | {v:.4f} | {r:.3f} |")
        return 0
    sizes = [float(x) for x in args.sizes.split(",")]
    rows = detection_delays(sc, args.controller, sizes)
    print(f"{sc.name} trajectory, sensors {args.sensors}, {args.controller}: detection delay [ms] "
          "of a velocity loss from 8 s (loss fraction k: v_real = (1 - k) v, or omega likewise)\n")
    print("| loss | profile | " + " | ".join(f"k = {s:g}" for s in sizes) + " |")
    print("|---|---|" + "---|" * len(sizes))
    for ch in ("v_loss_frac", "omega_loss_frac"):
        for ramp in (0.0, 2.0):
            cells = []
            for r in rows:
                if r["channel"] == ch and r["ramp_in_s"] == ramp:
                    d = r["delay_s"]
                    cells.append("missed" if d is None else f"{d * 1e3:.0f} ({r['by']})")
            prof = "step" if ramp == 0 else f"ramp over {ramp:g} s"
            print(f"| {'Δv' if ch == 'v_loss_frac' else 'Δω'} | {prof} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
