"""Case 2 in lockstep on the virtual bus, over CiA 402 and over ODrive, against the FMU link.

Tolerances (docs/drives.md, "Case 2 against the FMU link"):

- float32 on the wire (ODrive torques and velocities; the pose frames of both profiles):
  1e-3 relative on every tracking metric (the issue's figure for ODrive); the observer's
  estimation errors absolutely within k_FO x half a float32 ulp of the largest pose
  component of the run (the observer feeds the measured pose through its gain k_FO).
- CiA 402 adds the per-mille torque quantisation: each wheel torque is rounded to
  q = gear ratio x 0x6076 / 1000 (0.01 N m with the shipped generic drive), an error e(t)
  with |e| <= q/2. A metric is a norm of the pose error, so by the triangle inequality its
  change is at most the same norm of the pose deviation the quantisation causes. That
  deviation is bounded from the closed loop's response to the extreme constant
  disturbances of that size, measured on the FMU in the same test: +q/2 on both wheels
  (the common mode, v) and +-q/2 (the differential mode, omega); the bound is twice the sum
  of the two (superposition over the two modes, and a factor 2 for the loop's overshoot and
  for the fact that a constant disturbance is not the worst signal of its amplitude).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from wmr_hil.bridges.can.cia402.config import DEFAULT_EDS
from wmr_hil.bridges.can.settings import CAN_CONFIG_DIR, load_settings
from wmr_hil.seam.faults import FaultSpec
from wmr_hil.run.recording import load_recording
from wmr_hil.run.runner import run_scenario

pytestmark = [pytest.mark.can, pytest.mark.fmu, pytest.mark.slow]
CONTROLLERS = ("pid", "ipid", "ftc")
TRACKING = ("rmse_x_m", "rmse_y_m", "rmse_theta_rad", "rmse_position_m", "max_position_error_m",
            "rmse_position_after_fault_m")
REL_FLOAT32 = 1e-3


def _rec(res_dir, sc, name, plant):
    meta, cols = load_recording(next(res_dir.glob(f"{sc.name}_{name}_{plant}*.csv")))
    return cols


def _float32_half_ulp(v: float) -> float:
    return 0.5 * 2.0 ** (math.floor(math.log2(abs(v))) - 23) if v else 0.0


@pytest.fixture(scope="module")
def fmu_runs(case2, tmp_path_factory):
    """The FMU link on case 2, and the same with the extreme constant quantisation errors."""
    s = load_settings(CAN_CONFIG_DIR / "cia402.toml")
    import canopen
    rated_mnm = canopen.import_od(str(DEFAULT_EDS), 1)[0x6076].default  # what the drives report
    gears = {w: c.gear_ratio for w, c in s.profile_config.wheels.items()}
    q = {w: g * rated_mnm * 1e-6 for w, g in gears.items()}  # N m at the wheel per per mille
    out = {"q": q}
    for tag, signs in (("base", None), ("common", (1, 1)), ("diff", (1, -1))):
        rec = tmp_path_factory.mktemp(f"fmu_{tag}")
        sc = case2
        if signs is not None:
            sc = copy.copy(case2)
            sc.faults = list(case2.faults) + [
                FaultSpec("tau_left", "bias", 0.0, value=signs[0] * q["left"] / 2),
                FaultSpec("tau_right", "bias", 0.0, value=signs[1] * q["right"] / 2)]
        out[tag] = {n: (run_scenario(sc, n, "fmu", record_dir=rec), _rec(rec, sc, n, "fmu")) for n in CONTROLLERS}
    return out


def _deviation_norms(a, b, t0, t1, onset):
    t = a["t_s"]
    w = (t >= t0) & (t <= t1)
    wf = w & (t >= onset)
    dx, dy = a["x_true_m"] - b["x_true_m"], a["y_true_m"] - b["y_true_m"]
    dth = a["theta_true_rad"] - b["theta_true_rad"]
    dp = np.hypot(dx, dy)
    rms = lambda v, m: float(np.sqrt(np.mean(v[m] ** 2)))  # noqa: E731
    return {"rmse_x_m": rms(dx, w), "rmse_y_m": rms(dy, w), "rmse_theta_rad": rms(dth, w),
            "rmse_position_m": rms(dp, w), "rmse_position_after_fault_m": rms(dp, wf),
            "max_position_error_m": float(np.max(dp[w]))}


def quantisation_bounds(fmu_runs, case2, name) -> dict[str, float]:
    base = fmu_runs["base"][name][1]
    ev = (case2.eval_start_s, case2.eval_end_s, case2.fault_onset_s)
    c = _deviation_norms(fmu_runs["common"][name][1], base, *ev)
    d = _deviation_norms(fmu_runs["diff"][name][1], base, *ev)
    return {k: 2.0 * (c[k] + d[k]) for k in TRACKING}


def observer_tolerance(fmu_runs, name) -> float:
    cols = fmu_runs["base"][name][1]
    big = max(float(np.max(np.abs(cols[k]))) for k in ("x_true_m", "y_true_m", "theta_true_rad"))
    k_fo = 200.0
    return k_fo * _float32_half_ulp(big)


@pytest.mark.parametrize("profile", ("cia402", "odrive"))
def test_case2_in_lockstep_equals_the_fmu_link(case2, fmu_runs, profile, tmp_path):
    cfg = CAN_CONFIG_DIR / f"{profile}.toml"
    for name in CONTROLLERS:
        res = run_scenario(case2, name, "can", {"link_config": cfg})
        ref = fmu_runs["base"][name][0]
        assert res.completed and res.ticks == ref.ticks
        bound = quantisation_bounds(fmu_runs, case2, name) if profile == "cia402" else dict.fromkeys(TRACKING, 0.0)
        for k in TRACKING:
            tol = REL_FLOAT32 * abs(ref.metrics[k]) + bound[k]
            got = abs(res.metrics[k] - ref.metrics[k])
            print(f"{profile} {name} {k}: |diff| {got:.3e} <= tol {tol:.3e} "
                  f"(float32 {REL_FLOAT32 * abs(ref.metrics[k]):.3e} + quantisation {bound[k]:.3e})")
            assert got <= tol, (profile, name, k, got, tol)
        if case2.controller(name).observer:
            tol = observer_tolerance(fmu_runs, name)
            for k in ("rmse_dv_estimate_mps", "rmse_domega_estimate_radps"):
                got = abs(res.observer[k] - ref.observer[k])
                print(f"{profile} {name} observer {k}: |diff| {got:.3e} <= {tol:.3e}")
                assert got <= tol, (profile, name, k, got, tol)
            assert res.observer["fault_detection_time_s"] == ref.observer["fault_detection_time_s"]


def test_the_quantisation_bound_is_not_vacuous(case2, fmu_runs):
    """The bound is small against the metrics (the CiA 402 comparison means something):
    below 2 % of every ftc tracking metric and 0.5 % of the baselines'."""
    for name in CONTROLLERS:
        b = quantisation_bounds(fmu_runs, case2, name)
        ref = fmu_runs["base"][name][0].metrics
        for k in TRACKING:
            assert b[k] < (0.02 if name == "ftc" else 0.005) * ref[k], (name, k, b[k], ref[k])
