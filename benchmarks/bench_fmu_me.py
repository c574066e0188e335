"""The closed-loop tick on the Model Exchange plant (CVode, Euler, RK4 between ticks) beside
the co-simulation tick and beside ``fmpy.simulate_fmu`` on the same FMU, in one run.

    .venv/bin/python benchmarks/bench_fmu_me.py [--steps 3000] [--rounds 2]

Per 1 ms step, in microseconds: ``run_scenario(case2, ftc, plant=fmu)`` (controller,
observer, fault layer, metrics, the FMU exchange) with the project's plant FMU (FMI 2.0)
through its co-simulation interface and through Model Exchange with each solver; and
``fmpy.simulate_fmu`` on the same FMU, open loop from an input table, as Co-Simulation and
as Model Exchange (CVode, Euler) -- fmpy's own loops, the baselines. Rounds alternate the
order; the median is printed. Bounded: about 30 s at the defaults.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from benchutil import machine_state, median  # noqa: E402

from wmr_hil.bridges.fmu.mapping import DEFAULT_PLANT_CONFIG  # noqa: E402
from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.resources import resolve_scenario  # noqa: E402
from wmr_hil.run.runner import run_scenario  # noqa: E402
from wmr_hil.seam.fmubuild import ensure_fmu  # noqa: E402

DT = 1e-3
PLANTS = {"co-simulation": {}, "ME cvode (rtol 1e-8)": {"interface": "model-exchange"},
          "ME rk4 (1 ms)": {"interface": "model-exchange", "solver": "rk4"},
          "ME euler (1 ms)": {"interface": "model-exchange", "solver": "euler"}}


def closed_loop_us(sc, extra: dict, steps: int) -> float:
    import tomllib

    doc = tomllib.loads(DEFAULT_PLANT_CONFIG.read_text())
    doc["fmu"] = dict(doc["fmu"], **extra)
    t0 = time.perf_counter()
    res = run_scenario(sc, "ftc", "fmu", {"plant_config": doc}, duration_s=steps * DT)
    assert res.completed and res.ticks == steps, res.stop_reason
    return (time.perf_counter() - t0) / steps * 1e6


def fmpy_us(fmi_type: str, solver: str | None, steps: int) -> float:
    from fmpy import simulate_fmu

    t = np.arange(steps + 1) * DT
    cols = ["tau_left_Nm", "tau_right_Nm", "delta_mass_kg", "delta_inertia_kgm2", "v_loss_frac",
            "omega_loss_frac"]
    table = np.zeros(len(t), dtype=[("time", float)] + [(c, float) for c in cols])
    table["time"], table["tau_left_Nm"], table["tau_right_Nm"] = t, 2.0 + np.sin(t), 1.0 + np.cos(t)
    kw = {} if solver is None else {"solver": solver, "relative_tolerance": 1e-8}
    t0 = time.perf_counter()
    simulate_fmu(str(ensure_fmu("2.0")), fmi_type=fmi_type, stop_time=steps * DT, step_size=DT,
                 output_interval=DT, input=table, output=["x_m", "y_m", "theta_rad"], validate=False, **kw)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    sc = load_scenario(resolve_scenario("case2"))
    print(machine_state("bench_fmu_me  "))
    jobs = {f"closed loop ftc, {k}": (lambda e=e: closed_loop_us(sc, e, a.steps)) for k, e in PLANTS.items()}
    jobs.update({"fmpy.simulate_fmu, co-simulation": lambda: fmpy_us("CoSimulation", None, a.steps),
                 "fmpy.simulate_fmu, ME CVode (rtol 1e-8)": lambda: fmpy_us("ModelExchange", "CVode", a.steps),
                 "fmpy.simulate_fmu, ME Euler (1 ms)": lambda: fmpy_us("ModelExchange", "Euler", a.steps)})
    out: dict[str, list[float]] = {k: [] for k in jobs}
    for r in range(a.rounds):
        for k in (list(jobs) if r % 2 == 0 else list(jobs)[::-1]):
            out[k].append(jobs[k]())
    base = median(out["closed loop ftc, co-simulation"])
    print(f"{'per 1 ms step, median of ' + str(a.rounds) + ' rounds':55s} {'us':>9s}  x co-sim tick")
    for k, v in out.items():
        print(f"{k:55s} {median(v):9.1f}  {median(v) / base:6.2f}")
    print(machine_state("end  "))


if __name__ == "__main__":
    main()
