"""What real sensing must show (issue 11), by ``wmr-hil compare`` on the reference plant:
the noise-robust variants against the baselines on the same estimated pose, detection
within 100 ms, the oracle floor, the false-alarm calibration, and the realistic robot."""

import json

import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.config.scenario import load_scenario

#: claims over whole scenarios (compare of four to six controllers each): the slow tier
pytestmark = pytest.mark.slow


def _compare(tmp_path, scenario, *extra):
    out = tmp_path / f"{scenario}.json"
    code, stdout, err = run_cli("compare", str(SCENARIOS / f"{scenario}.toml"), "--plant",
                                "reference", "--json", str(out), *extra)
    assert code == 0, err
    return json.loads(out.read_text()), stdout


@pytest.fixture(scope="module")
def lidar(tmp_path_factory):
    return _compare(tmp_path_factory.mktemp("lidar"), "case2_lidar")


def test_lidar_case2_noise_robust_variant_within_0_3_of_the_better_baseline(lidar):
    doc, out = lidar
    c = doc["controllers"]
    assert set(c) == {"pid", "ipid", "ftc", "ftc_obs", "ftc_ekf", "oracle"}
    assert all(m["on_estimator"] for m in c.values())  # the same estimated pose for all
    base = min(c["pid"]["rmse_position_after_fault_m"], c["ipid"]["rmse_position_after_fault_m"])
    best = min(c[n]["rmse_position_after_fault_m"] for n in ("ftc_obs", "ftc_ekf"))
    assert best <= 0.3 * base, (best, base)
    assert "lidar: pose 20 Hz, 30 ms" in out and "x oracle" in out


def test_lidar_case2_detection_within_100ms_and_every_detector_reports(lidar):
    doc, _ = lidar
    c = doc["controllers"]
    for name in ("ftc", "ftc_obs", "ftc_ekf"):
        m = c[name]
        assert 8.0 <= m["fault_detection_time_s"] <= 8.1, name
        assert m["false_alarms_per_hour"] == 0.0 and m["missed_detections"] == 0
        assert m["detected_as"] == "velocity loss (Δv, Δω)"
    for name in ("pid", "ipid", "oracle"):  # they do not detect: the keys say so
        assert c[name]["fault_detection_time_s"] is None
        assert c[name]["false_alarms_per_hour"] is None


def test_the_oracle_is_the_floor_and_compare_prints_the_ratio(lidar):
    doc, out = lidar
    c = doc["controllers"]
    assert c["oracle"]["ratio_to_oracle"] == 1.0
    assert all(m["ratio_to_oracle"] > 1.0 for n, m in c.items() if n != "oracle")


def test_mocap_case2_within_0_1_of_the_best_baseline(tmp_path):
    doc, _ = _compare(tmp_path, "case2_mocap", "--controllers-list", "pid,ipid,ftc_obs,ftc_ekf")
    c = doc["controllers"]
    base = min(c["pid"]["rmse_position_after_fault_m"], c["ipid"]["rmse_position_after_fault_m"])
    best = min(c[n]["rmse_position_after_fault_m"] for n in ("ftc_obs", "ftc_ekf"))
    assert best <= 0.1 * base, (best, base)
    assert 8.0 <= c["ftc_obs"]["fault_detection_time_s"] <= 8.1


def test_ideal_case2_gap_to_the_oracle_and_what_bounds_it():
    """ftc (the paper's, unchanged) is 3.7x the oracle. What bounds it: its structure
    leaves the compensation's rate out of y_d', and its observer lags a changing fault
    (first order, k_FO): the oracle given exactly those two handicaps comes within 10 % of
    ftc. The estimator's fault states, with the rate in y_d', come within 1.5x."""
    from wmr_hil.cli.studies import oracle_gap
    sc = load_scenario(SCENARIOS / "case2.toml")
    rows = dict(oracle_gap(sc))
    vals = list(rows.values())
    oracle, no_rate, lagged, ftc, ekf = vals
    assert ftc > 1.5 * oracle  # the gap is real ...
    assert lagged <= ftc <= 1.1 * lagged  # ... and the two handicaps explain it
    assert no_rate > 1.5 * oracle and lagged > no_rate
    assert ekf <= 1.5 * oracle


def test_realistic_robot_case1_ranks_the_controllers(tmp_path):
    doc, _ = _compare(tmp_path, "case1_realistic")
    c = doc["controllers"]
    pid, ipid, ftc = (c[n]["rmse_position_m"] for n in ("pid", "ipid", "ftc"))
    # friction needs torque all the time: PID's integral is too weak for it, the
    # model-free F_hat absorbs it
    assert pid > 100 * ipid and ftc <= 1.01 * ipid
    frictionless, _ = _compare(tmp_path, "case1", "--controllers-list", "pid,ipid")
    f = frictionless["controllers"]
    assert pid > 100 * f["pid"]["rmse_position_m"]  # friction is what changed


def test_torque_faults_matter_on_a_circle_with_friction(tmp_path):
    doc, _ = _compare(tmp_path, "circle_half_torque_realistic", "--controllers-list", "pid,ipid")
    c = doc["controllers"]
    healthy, _ = _compare(tmp_path, "case1_realistic", "--controllers-list", "pid")
    assert c["pid"]["rmse_position_after_fault_m"] > 1.5 * healthy["controllers"]["pid"]["rmse_position_m"]
    assert c["ipid"]["rmse_position_after_fault_m"] < 0.01 * c["pid"]["rmse_position_after_fault_m"]


@pytest.mark.slow
def test_fault_free_lidar_calibration_on_a_shorter_run(tmp_path):
    """fault_free_1h_lidar's calibration on its first 300 s: no false alarm at the
    calibrated threshold (target 0.01 per hour); the innovation tests' tails follow chi^2
    (exceedances of the 1e-2 and 1e-3 quantiles as expected, Poisson 4 sigma; the fault
    states' Wald statistic is a slowly moving estimate, far from white, so the union
    bound over its samples is conservative and its tail is not counted); and the
    threshold follows the target: at 3600 per hour it does raise alarms, not more than
    the union bound allows. The full hour: docs/sensing.md (0 false alarms)."""
    import math
    from wmr_hil.cli.studies import run_variant
    sc = load_scenario(SCENARIOS / "fault_free_1h_lidar.toml")
    res = run_variant(sc, sc.controller("ftc_obs"), duration_s=300.0)
    o = res.observer
    assert o["false_alarms"] == 0 and o["false_alarms_per_hour"] == 0.0
    assert o["calibration"]["false_alarms_per_hour_target"] == 0.01
    for kind, st in o["statistics"].items():
        assert st["peak"] < st["threshold"], kind
        if kind == "fault":
            continue
        for ex in st["exceedances"][:2]:
            e = ex["expected"]
            assert abs(ex["observed"] - e) <= 4 * math.sqrt(e) + 1, (kind, ex)
    import copy
    from dataclasses import replace
    loose = copy.copy(sc)
    loose.estimator = replace(sc.estimator, false_alarms_per_hour=3600.0)
    r2 = run_variant(loose, sc.controller("ftc_obs"), duration_s=60.0)
    n = r2.observer["false_alarms"]
    assert 0 < n <= 3600.0 * (60.0 - 5.0) / 3600.0 * 1.5


def test_radius_mismatch_case2_calibrated_within_0_3_of_the_better_baseline(tmp_path):
    """Issue 24: both wheels 2 % larger than the robot file, the odometry calibrated
    online: no alarm anywhere before the fault (the scoring that counts every alarm),
    detection within 100 ms as a velocity loss, ftc_obs at most 0.3x the better
    baseline, and the radii within 0.2 % of the plant's."""
    doc, _ = _compare(tmp_path, "case2_lidar_radius_plus2", "--controllers-list",
                      "pid,ipid,ftc_obs")
    c = doc["controllers"]
    base = min(c["pid"]["rmse_position_after_fault_m"], c["ipid"]["rmse_position_after_fault_m"])
    m = c["ftc_obs"]
    assert m["rmse_position_after_fault_m"] <= 0.3 * base, (m, base)
    assert 8.0 <= m["fault_detection_time_s"] <= 8.1
    assert m["false_alarms"] == 0 and m["false_alarms_before_evaluation"] == 0
    assert m["fault_mode_without_fault_s"] == 0.0
    assert m["detected_as"] == "velocity loss (Δv, Δω)"
    conv = doc["observer"]["odometry_calibration"]["convergence"]
    assert conv["wheel_radius_left_m"]["final_error_frac"] < 0.002
    assert conv["wheel_radius_right_m"]["final_error_frac"] < 0.002
    assert doc["plant_robot"]["differs_from_model"]["wheel_radius_left_m"]["plant"] == 0.102
