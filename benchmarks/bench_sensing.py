"""Per-tick cost of real sensing: the state estimator (with its detector), the observer on
its output, and the whole fused controller, beside the paper's controller in the same run;
and the wall time of a whole case2_lidar run on the reference plant.

    .venv/bin/python benchmarks/bench_sensing.py [--repeat 3]

Per tick (median and p99 over a whole case 2 run, 40 000 ticks, perf_counter_ns around
each call):
- baseline: the timer around an empty call; ``ftc`` (the paper's controller on ideal
  sensing) and ``pid`` on ideal sensing, as bench_core measures them;
- ``estimator.step`` (EKF + replay of the delayed pose + detector), replayed open loop on
  the readings a case2_lidar run produced (so it is timed alone, on real inputs);
- the paper's observer fed with that estimate, the same way;
- the fused controllers ``ftc_obs`` and ``ftc_ekf`` in the closed loop (estimator,
  detector, observer or fault states, outer law, i-PID).
Aims (issue 11): the whole fused controller <= 15 us per tick (median);
case2_lidar on the reference plant < 2 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.sensing.detection import Detector, calibrate  # noqa: E402
from wmr_hil.sensing.estimator import PoseEstimator  # noqa: E402
from wmr_hil.seam.faults import FaultLayer  # noqa: E402
from wmr_hil.control.observer import FaultObserver  # noqa: E402
from wmr_hil.seam.reference import ReferencePlantLink  # noqa: E402
from wmr_hil.run.runner import run_scenario  # noqa: E402
from wmr_hil.run.sensing import build_controller, sensor_model  # noqa: E402

SCEN = ROOT / "configs" / "scenarios"


def pct(xs: list[int], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] / 1e3


def closed_loop(sc, name: str, keep_readings: bool = False):
    """Per-tick controller.update times [ns] over a whole run (and the readings)."""
    spec = sc.controller(name)
    link = ReferencePlantLink(sc.robot, sc.initial, sc.rk4_step_s)
    layer = FaultLayer(link, sc.faults, sc.dt_s, spec.model, sensors=sensor_model(sc, spec))
    ctrl = build_controller(sc, spec, layer)
    dt = sc.dt_s
    n = int(round(sc.duration_s / dt))
    ns = [0] * n
    readings = []
    clock = time.perf_counter_ns
    m = layer.start()
    for k in range(n):
        t = k * dt
        layer.begin_tick(t)
        if keep_readings:
            readings.append((m, t, ctrl.ref))
        t0 = clock()
        tl, tr = ctrl.update(m, t, dt)
        ns[k] = clock() - t0
        a, b = layer.command(tl, tr)
        m = layer.deliver(a, b, dt)
    if keep_readings:  # the reference each tick used
        readings = [(m_, t_, None) for (m_, t_, _r) in readings]
    return ns, readings, ctrl


def estimator_alone(sc, readings):
    """estimator.step (+ detector) replayed on recorded readings: ns per tick, and the
    estimates (for the observer's replay)."""
    spec = sc.controller("ftc_obs")
    est = PoseEstimator(sc.estimator, sc.sensors, spec.model, sc.dt_s, sc.initial)
    det = Detector(calibrate(sc.estimator, sc.sensors, 1.0 / sc.dt_s))
    clock = time.perf_counter_ns
    ns = [0] * len(readings)
    out = []
    dt = sc.dt_s
    for k, (m, t, _r) in enumerate(readings):
        t0 = clock()
        x, y, th = est.step(m, t, dt)
        det.update(t, est)
        if det.alarm:
            est.declare_fault()
        ns[k] = clock() - t0
        out.append((t, x, y, th, m.v_mps, m.omega_radps))
    return ns, out


def observer_alone(sc, estimates):
    obs = FaultObserver(sc.controller("ftc_obs").k_fo)
    traj = sc.trajectory
    refs = [traj.sample(t) for (t, *_r) in estimates]
    clock = time.perf_counter_ns
    ns = [0] * len(estimates)
    dt = sc.dt_s
    for k, ((t, x, y, th, v, w), ref) in enumerate(zip(estimates, refs)):
        t0 = clock()
        obs.update(x, y, th, ref, v, w, dt)
        ns[k] = clock() - t0
    return ns


def timer_baseline(n: int = 40000) -> list[int]:
    def empty(a, b, c):
        return a

    clock = time.perf_counter_ns
    xs = [0] * n
    for k in range(n):
        t0 = clock()
        empty(k, 0.0, 0.0)
        xs[k] = clock() - t0
    return xs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="whole-run repetitions (best is kept)")
    args = ap.parse_args()
    ideal = load_scenario(SCEN / "case2.toml")
    lidar = load_scenario(SCEN / "case2_lidar.toml")
    print("machine: shared 2-core VM; same-run baselines, figures in microseconds\n")
    print(f"{'per tick [us]':<44}{'median':>9}{'p99':>9}")
    rows = [("baseline: timer + empty call", timer_baseline())]
    for name in ("pid", "ftc"):
        rows.append((f"{name}, ideal sensing (the paper's, baseline)", closed_loop(ideal, name)[0]))
    ns_obs_loop, readings, _ = closed_loop(lidar, "ftc_obs", keep_readings=True)
    ns_est, estimates = estimator_alone(lidar, readings)
    rows.append(("estimator.step + detector (lidar), alone", ns_est))
    rows.append(("observer on the estimate, alone", observer_alone(lidar, estimates)))
    rows.append(("fused ftc_obs (lidar), whole controller", ns_obs_loop))
    rows.append(("fused ftc_ekf (lidar), whole controller", closed_loop(lidar, "ftc_ekf")[0]))
    rows.append(("fused pid (lidar), whole controller", closed_loop(lidar, "pid")[0]))
    for label, ns in rows:
        print(f"{label:<44}{pct(ns, 0.5):>9.2f}{pct(ns, 0.99):>9.2f}")
    base = pct(rows[2][1], 0.5)
    fused = pct(ns_obs_loop, 0.5)
    print(f"\nfused ftc_obs / paper's ftc (median): {fused / base:.2f}x; aim: fused <= 15 us "
          f"-> {'met' if fused <= 15.0 else 'missed'}")
    print(f"\nwhole runs, {lidar.duration_s:.0f} s simulated at {1 / lidar.dt_s:.0f} Hz, reference "
          "plant, no recording (best / median of --repeat):")
    print(f"{'scenario, controller':<32}{'best [s]':>10}{'median [s]':>12}{'x real time':>13}")
    for sc, name in ((ideal, "ftc"), (lidar, "ftc_obs"), (lidar, "ftc_ekf"), (lidar, "pid")):
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            run_scenario(sc, name, "reference")
            walls.append(time.perf_counter() - t0)
        best = min(walls)
        print(f"{sc.name + ', ' + name:<32}{best:>10.3f}{statistics.median(walls):>12.3f}"
              f"{sc.duration_s / best:>13.1f}")
    print("aim: case2_lidar < 2 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
