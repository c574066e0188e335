"""Statistical detection (wmr_hil/sensing/detection.py): the chi^2 tail, the calibration from a
false-alarm rate and the sensor model, the scoring, and the onset of the after-fault
metrics (noise is not a fault)."""

import math

import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.config.scenario import load_scenario
from wmr_hil.sensing.detection import (Calibration, calibrate, chi2_isf, chi2_sf, detection_report,
                               fault_windows)
from wmr_hil.sensing.estimator import EstimatorSpec
from wmr_hil.seam.faults import FaultSpec
from wmr_hil.sensing.sensors import PRESETS


def test_chi2_tail_against_tabulated_quantiles():
    # (alpha, dof, quantile) from the standard tables
    for a, k, q in ((0.05, 1, 3.841459), (0.05, 2, 5.991465), (0.05, 3, 7.814728),
                    (0.01, 5, 15.086272), (0.001, 10, 29.588298), (0.05, 30, 43.772972)):
        assert chi2_isf(a, k) == pytest.approx(q, rel=1e-6)
        assert chi2_sf(q, k) == pytest.approx(a, rel=1e-5)
    assert chi2_sf(2 * math.log(1e9), 2) == pytest.approx(1e-9)  # 2 dof: exp(-x/2)
    # large dof (Wilson-Hilferty): the 99 % quantile of chi^2(1000) is 1106.97
    assert chi2_isf(0.01, 1000) == pytest.approx(1106.97, rel=1e-3)


def test_thresholds_follow_the_target_rate_and_the_sensor_rates():
    """alpha = F / (tests x statistics per hour): ten times the rate, ten times alpha; a
    sensor twice as fast halves its alpha; the expected false alarms per hour (the union
    bound, sum of n alpha) is the target."""
    cal = calibrate(EstimatorSpec(false_alarms_per_hour=0.01), PRESETS["lidar"], 1000.0)
    assert set(cal.tests) == {"gyro", "pose", "fault"}
    assert sum(cal.tests[k][0] * cal.alpha[k] for k in cal.tests) == pytest.approx(0.01)
    assert cal.alpha["pose"] == pytest.approx(0.01 / 3 / (20 * 3600))
    assert cal.threshold["gyro"] == pytest.approx(chi2_isf(0.01 / 3 / (200 * 3600), 1))
    looser = calibrate(EstimatorSpec(false_alarms_per_hour=0.1), PRESETS["lidar"], 1000.0)
    assert looser.alpha["pose"] == pytest.approx(10 * cal.alpha["pose"])
    assert looser.threshold["pose"] < cal.threshold["pose"]
    mocap = calibrate(EstimatorSpec(false_alarms_per_hour=0.01), PRESETS["mocap"], 1000.0)
    assert mocap.alpha["pose"] == pytest.approx(cal.alpha["pose"] / 5)  # 100 Hz vs 20 Hz
    odo = calibrate(EstimatorSpec(), PRESETS["odometry_only"], 1000.0)
    assert odo.tests == {}  # nothing to test against


def test_outliers_in_the_sensor_model_ask_for_a_run_of_samples():
    cal = Calibration(0.01, 0.0, 20.0, True, outlier_probability=0.01)
    k = cal.pose_run
    n = 20 * 3600
    share = 0.01 / 2
    assert n * 0.01 ** k <= 0.5 * share < n * 0.01 ** (k - 1)
    assert n * (0.01 + cal.alpha["pose"]) ** k <= share * 1.0001


def test_detection_report_scores_windows_false_alarms_and_misses():
    windows = [(8.0, 12.0), (20.0, math.inf)]
    episodes = [[3.0, 3.1, "pose"], [6.0, 6.2, "gyro"], [8.05, 12.5, "gyro"],
                [12.6, 12.7, "fault"], [15.0, 15.1, "pose"]]
    rep = detection_report(episodes, windows, t0_s=5.0, t_end_s=30.0)
    assert rep["fault_detection_time_s"] == 8.05
    assert rep["detection_delay_s"] == pytest.approx(0.05)
    assert rep["missed_detections"] == 1  # nothing in the second window
    # 3.0 is before t0; 6.0 and 15.0 are false; 12.6 is within clear_s of the end
    assert rep["false_alarms"] == 2
    free = (8.0 - 5.0) + (20.0 - 13.0)
    assert rep["fault_free_hours"] == pytest.approx(free / 3600)
    assert rep["false_alarms_per_hour"] == pytest.approx(2 / (free / 3600))


def test_every_alarm_is_scored_before_the_evaluation_and_in_fault_mode():
    """Issue 24: an episode before the evaluation start is reported (not dropped), each
    episode is listed, and the controller's fault-mode time outside every window (plus
    clear_s) is the time in fault mode without a fault."""
    windows = [(8.0, 12.0), (20.0, math.inf)]
    episodes = [[0.13, 39.9, "gyro"], [3.0, 3.1, "pose"], [8.05, 12.5, "gyro"],
                [15.0, 15.1, "pose"]]
    modes = [[0.13, 2.5], [8.05, 14.0], [15.0, math.inf]]
    rep = detection_report(episodes, windows, t0_s=5.0, t_end_s=30.0, modes=modes)
    assert rep["false_alarms_before_evaluation"] == 2  # 0.13 and 3.0: counted apart
    assert rep["false_alarms"] == 1  # 15.0, as before
    assert [e["kind"] for e in rep["alarm_episodes"]] == [
        "false_alarm", "false_alarm", "detection", "false_alarm"]
    assert rep["alarm_episodes"][0]["end_s"] == 39.9 and rep["alarm_episodes_total"] == 4
    # the faulty spans: [8, 13) and [20, inf); mode time outside them, up to t_end = 30:
    # 2.37 s, 1 s (13..14) and 5 s (15..20)
    expect = (2.5 - 0.13) + (14.0 - 13.0) + (20.0 - 15.0)
    assert rep["fault_mode_without_fault_s"] == pytest.approx(expect)
    assert [e["without_fault_s"] for e in rep["fault_mode_episodes"]] == pytest.approx(
        [2.5 - 0.13, 1.0, 5.0])
    assert rep["fault_mode_episodes"][2]["end_s"] is None  # never released
    # overlapping settle tails are merged, not counted twice
    rep = detection_report([], [(1.0, 2.0), (2.5, 4.0)], 0.0, 10.0, modes=[[1.0, 6.0]])
    assert rep["fault_mode_without_fault_s"] == pytest.approx(1.0)  # 5..6


def test_noise_is_not_a_fault_window():
    fs = [FaultSpec("pose", "noise", 0.0, math.inf, value=0.001),
          FaultSpec("v_loss_frac", "plant", 8.0, math.inf, value=0.2),
          FaultSpec("tau_left", "bias", 10.0, 11.0, value=0.5)]
    assert fault_windows(fs) == [(8.0, math.inf)]


def test_onset_is_the_first_real_fault_not_the_noise_from_t0(tmp_path):
    """The bug: noise declared from t = 0 moved the onset to 0 and every after-fault
    metric with it. Noise is not a fault: the onset stays at the first real fault."""
    text = (SCENARIOS / "case2.toml").read_text() + '''
[[faults]]
channel = "pose"
kind = "noise"
start_s = 0.0
value = 0.0001
'''
    p = tmp_path / "noisy.toml"
    p.write_text(text)
    sc = load_scenario(p, robot_path=SCENARIOS.parent / "robot.toml",
                       controllers_path=SCENARIOS.parent / "controllers.toml")
    assert sc.fault_onset_s == 8.0
    code, out, err = run_cli("run", str(p), "--plant", "reference", "--controller", "pid",
                             "--duration", "10.0", "--json", str(tmp_path / "r.json"))
    assert code == 0, err
    import json
    doc = json.loads((tmp_path / "r.json").read_text())
    m = doc["controllers"]["pid"]
    # after-fault is 8..10 s, not the whole run: it differs from the whole-run RMS
    assert m["rmse_position_after_fault_m"] != pytest.approx(m["rmse_position_m"], rel=0.05)
    only_noise = (SCENARIOS / "case1.toml").read_text() + text[text.index("[[faults]]\nchannel = \"pose\""):]
    p2 = tmp_path / "noise_only.toml"
    p2.write_text(only_noise)
    sc2 = load_scenario(p2, robot_path=SCENARIOS.parent / "robot.toml",
                        controllers_path=SCENARIOS.parent / "controllers.toml")
    assert sc2.fault_onset_s is None


def test_ramp_in_profile_rises_over_its_time():
    from wmr_hil.seam.schedule import ScheduledChannel
    ch = ScheduledChannel("v_loss_frac", "step", 8.0, math.inf, value=0.25, ramp_in_s=2.0)
    f = ch.compile()
    assert f(7.9) == 0.0 and f(8.0) == 0.0
    assert f(9.0) == pytest.approx(0.125) and f(10.0) == 0.25 and f(30.0) == 0.25
    sin = ScheduledChannel("v_loss_frac", "v_proportional_sinusoid", 8.0, math.inf,
                           amplitude=0.25, omega_radps=1.0, ramp_in_s=2.0)
    assert sin.value_at(9.0) == pytest.approx(0.5 * 0.25 * math.sin(9.0))
    sc = load_scenario(SCENARIOS / "case2_ramp_lidar.toml")
    assert all(f.ramp_in_s == 2.0 for f in sc.fault_list)
