"""Open-loop cost per 1 ms step of the plant FMU: fmpy.simulate_fmu vs raw ctypes vs FmuLink.

Run: ``.venv/bin/python benchmarks/bench_fmu_openloop.py [n_steps]`` (default 40000).
``bench_fmpy_openloop`` and ``bench_raw_ctypes`` are importable baselines for the
closed-loop benchmark. Figures are wall-clock microseconds per step (best of ``repeat``).
"""

from __future__ import annotations

import ctypes
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from wmr_hil.seam.fmubuild import ensure_fmu  # noqa: E402

DT = 1e-3


def _best(fn, repeat: int) -> float:
    return min(fn() for _ in range(repeat))


def bench_fmpy_openloop(n_steps: int = 40000, fmi_version: str = "2.0", repeat: int = 1) -> float:
    """µs/step of ``fmpy.simulate_fmu`` driving our FMU with an input table (n_steps of 1 ms)."""
    from fmpy import simulate_fmu

    fmu = str(ensure_fmu(fmi_version))
    t = np.arange(n_steps + 1) * DT
    cols = ["tau_left_Nm", "tau_right_Nm", "delta_mass_kg", "delta_inertia_kgm2", "v_loss_frac",
            "omega_loss_frac"]  # every input, so fmpy does not warn about missing ones
    table = np.zeros(len(t), dtype=[("time", float)] + [(c, float) for c in cols])
    table["time"] = t
    table["tau_left_Nm"] = 2.0 + np.sin(t)
    table["tau_right_Nm"] = 1.0 + np.cos(t)

    def run() -> float:
        t0 = time.perf_counter()
        simulate_fmu(fmu, stop_time=n_steps * DT, step_size=DT, output_interval=DT, input=table,
                     output=["x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "wheel_left_radps",
                             "wheel_right_radps"], validate=False)
        return (time.perf_counter() - t0) / n_steps * 1e6

    return _best(run, repeat)


def bench_raw_ctypes(n_steps: int = 40000, fmi_version: str = "2.0", repeat: int = 3) -> float:
    """µs/step floor: set 2 reals, doStep, get 8 reals through ctypes, nothing else."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    fmu = ensure_fmu(fmi_version)
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(fmu))
    cls = FMU2Slave if fmi_version == "2.0" else FMU3Slave
    s = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier)
    s.instantiate()
    if fmi_version == "2.0":
        s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    uvr = (ctypes.c_uint * 2)(vr["tau_left_Nm"], vr["tau_right_Nm"])
    names = ["x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "v_real_mps", "wheel_left_radps",
             "wheel_right_radps"]
    yvr = (ctypes.c_uint * 8)(*[vr[n] for n in names])
    u = (ctypes.c_double * 2)()
    y = (ctypes.c_double * 8)()
    dbl, sz, vp = ctypes.c_double, ctypes.c_size_t, ctypes.c_void_p
    u32p, dblp, boolp = ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(dbl), ctypes.POINTER(ctypes.c_bool)
    comp = s.component
    if fmi_version == "2.0":
        set_, get_, step_ = s.dll["fmi2SetReal"], s.dll["fmi2GetReal"], s.dll["fmi2DoStep"]
        set_.argtypes = get_.argtypes = [vp, u32p, sz, dblp]
        step_.argtypes = [vp, dbl, dbl, ctypes.c_int]
    else:
        set_, get_, step_ = s.dll["fmi3SetFloat64"], s.dll["fmi3GetFloat64"], s.dll["fmi3DoStep"]
        set_.argtypes = get_.argtypes = [vp, u32p, sz, dblp, sz]
        step_.argtypes = [vp, dbl, dbl, ctypes.c_bool, boolp, boolp, boolp, dblp]
        flags = [ctypes.pointer(ctypes.c_bool()) for _ in range(3)] + [ctypes.pointer(dbl())]

    state = {"t": 0.0}

    def run() -> float:
        t = state["t"]
        t0 = time.perf_counter()
        if fmi_version == "2.0":
            for k in range(n_steps):
                u[0] = 2.0
                u[1] = 1.0
                set_(comp, uvr, 2, u)
                step_(comp, t, DT, 1)
                get_(comp, yvr, 8, y)
                t += DT
        else:
            f1, f2, f3, f4 = flags
            for k in range(n_steps):
                u[0] = 2.0
                u[1] = 1.0
                set_(comp, uvr, 2, u, 2)
                step_(comp, t, DT, True, f1, f2, f3, f4)
                get_(comp, yvr, 8, y, 8)
                t += DT
        state["t"] = t
        return (time.perf_counter() - t0) / n_steps * 1e6

    try:
        return _best(run, repeat)
    finally:
        s.terminate()
        s.freeInstance()


def bench_fmu_link(n_steps: int = 40000, plant_config=None, repeat: int = 3) -> float:
    """µs/step of ``FmuLink.exchange`` (torques in, Measurement out)."""
    from wmr_hil.bridges.fmu import FmuLink
    from wmr_hil.control.params import InitialState, RobotParams

    with FmuLink(RobotParams(), InitialState(), plant_config) as link:
        link.start()
        ex = link.exchange
        sin = math.sin

        def run() -> float:
            t0 = time.perf_counter()
            for k in range(n_steps):
                ex(2.0 + sin(k * DT), 1.0, DT)
            return (time.perf_counter() - t0) / n_steps * 1e6

        return _best(run, repeat)


def bench_reference_link(n_steps: int = 40000, repeat: int = 3) -> float:
    """µs/step of the pure-Python reference plant link, for scale."""
    from wmr_hil.control.params import InitialState, RobotParams
    from wmr_hil.seam.reference import ReferencePlantLink

    link = ReferencePlantLink(RobotParams(), InitialState())
    link.start()
    ex = link.exchange

    def run() -> float:
        t0 = time.perf_counter()
        for k in range(n_steps):
            ex(2.0 + math.sin(k * DT), 1.0, DT)
        return (time.perf_counter() - t0) / n_steps * 1e6

    return _best(run, repeat)


def main(argv: list[str]) -> None:
    n = int(argv[1]) if len(argv) > 1 else 40000
    ensure_fmu("2.0")
    ensure_fmu("3.0")
    rows = [
        ("fmpy.simulate_fmu, input table (FMI 2.0)", bench_fmpy_openloop(n, "2.0")),
        ("fmpy.simulate_fmu, input table (FMI 3.0)", bench_fmpy_openloop(n, "3.0")),
        ("raw ctypes set2/doStep/get8 (FMI 2.0)", bench_raw_ctypes(n, "2.0")),
        ("raw ctypes set2/doStep/get8 (FMI 3.0)", bench_raw_ctypes(n, "3.0")),
        ("FmuLink.exchange (FMI 2.0)", bench_fmu_link(n, None)),
        ("FmuLink.exchange (FMI 3.0)", bench_fmu_link(n, "wmr_plant_fmi3")),
        ("ReferencePlantLink.exchange (pure Python)", bench_reference_link(n)),
    ]
    print(f"open loop, {n} steps of {DT * 1e3:g} ms")
    print(f"{'':44s} {'us/step':>9s}")
    for name, us in rows:
        print(f"{name:44s} {us:9.2f}")


if __name__ == "__main__":
    main(sys.argv)
