"""Issue 24 on the sensing side: gyro drift, the assumed sensor model ([sensors.model]),
adaptive noise and the detector's warm-up, outliers the model does not expect,
isolation that says "ambiguous", and the online odometry calibration
(wmr_hil/sensing/calibration.py)."""

import math
import statistics

import pytest

from conftest import SCENARIOS
from wmr_hil.config.inputs import read_toml
from wmr_hil.config.scenario import load_scenario, scenario_from_data
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlant
from wmr_hil.sensing.detection import Calibration, Detector, calibrate
from wmr_hil.sensing.estimator import EstimatorSpec, PoseEstimator
from wmr_hil.sensing.isolation import VELOCITY_CHANNELS, Isolator
from wmr_hil.sensing.sensors import PRESETS, EncoderSpec, GyroSpec, SensorModel, SensorSpec

ROBOT = RobotParams()


def test_gyro_bias_drifts_as_a_random_walk_of_the_configured_density():
    """At rest the gyro reports its bias plus noise; with the noise off the bias steps
    between samples have the sigma walk sqrt(T), mean 0, and the bias starts at bias_radps."""
    walk, rate = 2e-3, 200.0
    spec = SensorSpec("t", None, EncoderSpec(), GyroSpec(rate, 0.0, 0.004, walk), seed=3,
                      ideal=False)
    plant = ReferencePlant(ROBOT, InitialState())
    sm = SensorModel(spec, ROBOT, 1e-3)
    sm.start(plant.measurement())
    zs, last = [], -math.inf
    for _ in range(10000):
        plant.step(0.0, 0.0, 1e-3)
        o = sm.sense(plant.measurement())
        if o.gyro_t_s > last:
            last = o.gyro_t_s
            zs.append(o.gyro_radps)
    steps = [b - a for a, b in zip(zs, zs[1:])]
    assert statistics.pstdev(steps) == pytest.approx(walk * math.sqrt(1 / rate), rel=0.07)
    assert abs(statistics.fmean(steps)) < 4 * walk * math.sqrt(1 / rate) / math.sqrt(len(steps))
    assert zs[0] == pytest.approx(0.004, abs=3 * walk * math.sqrt(1 / rate))
    # without drift the same spec reports the constant bias, as before
    const = SensorSpec("t", None, EncoderSpec(), GyroSpec(rate, 0.0, 0.004), ideal=False)
    sm = SensorModel(const, ROBOT, 1e-3)
    sm.start(plant.measurement())
    for _ in range(10):
        plant.step(0.0, 0.0, 1e-3)
        o = sm.sense(plant.measurement())
    assert o.gyro_radps == pytest.approx(0.004, abs=1e-12)


def test_a_drifting_gyro_widens_the_estimators_bias_walk():
    drift = SensorSpec("d", PRESETS["lidar"].pose, PRESETS["lidar"].encoders,
                       GyroSpec(200.0, 0.003, 0.005, 3e-4), ideal=False)
    spec = EstimatorSpec()
    plain = PoseEstimator(spec, PRESETS["lidar"], ROBOT, 1e-3, InitialState())
    est = PoseEstimator(spec, drift, ROBOT, 1e-3, InitialState())
    assert est._q_nominal[5] == pytest.approx(plain._q_nominal[5] + 9e-8)


def _with(raw_extra: dict, base: str = "case2_lidar"):
    raw = read_toml(SCENARIOS / f"{base}.toml", "scenario")
    for k, v in raw_extra.items():
        raw.setdefault(k, {}).update(v)
    return scenario_from_data(raw, SCENARIOS / f"{base}.toml")


def test_the_assumed_sensor_model_is_the_datasheet_not_the_truth():
    """Without [sensors.model] the estimator is given the simulated sensors (matched, as
    before); with it, the preset's datasheet values and the table's overrides, whatever
    the truth is."""
    sc = load_scenario(SCENARIOS / "case2_lidar.toml")
    assert sc.sensors_assumed is sc.sensors
    sc = load_scenario(SCENARIOS / "case2_lidar_noise_double.toml")
    assert sc.sensors.pose.sigma_xy_m == 0.02 and sc.sensors.gyro.sigma_radps == 0.006
    assert sc.sensors_assumed.pose == PRESETS["lidar"].pose
    assert sc.sensors_assumed.gyro == PRESETS["lidar"].gyro
    sc = _with({"sensors": {"model": {"pose": {"sigma_xy_m": 0.03}}}})
    assert sc.sensors_assumed.pose.sigma_xy_m == 0.03 and sc.sensors.pose.sigma_xy_m == 0.01
    from wmr_hil.run.sensing import build_controller
    ctrl = build_controller(sc, sc.controller("ftc_obs"), None)
    assert ctrl.est.r_xy == pytest.approx(0.03 ** 2)  # the estimator uses the assumption
    with pytest.raises(Exception, match="sensors.model"):
        _with({"sensors": {"model": {"gyro": {"enabled": False}}}})


def test_unexpected_outliers_budgeted_by_the_floor():
    """A datasheet without outliers gives a run of 1; the floor makes the pose test ask
    for a run long enough that 1 % outliers stay within the false-alarm budget."""
    none = calibrate(EstimatorSpec(), PRESETS["lidar"], 1000.0)
    floor = calibrate(EstimatorSpec(outlier_probability_floor=0.01), PRESETS["lidar"], 1000.0)
    assert none.pose_run == 1
    ref = Calibration(0.01, 200.0, 20.0, True, outlier_probability=0.01)
    assert floor.pose_run == ref.pose_run > 1


class _Est:
    gyro_nis = pose_nis = None
    pose_rejected = False
    fault_states = False


def test_detector_warm_up_allows_the_noise_margin_then_the_calibrated_threshold():
    cal = calibrate(EstimatorSpec(), PRESETS["lidar"], 1000.0)
    det = Detector(cal, warmup_s=10.0, margin=2.0)
    e = _Est()
    e.gyro_nis = 3.0 * cal.threshold["gyro"]  # 1.7 sigma-times over: within 2x the sigma
    assert not det.update(5.0, e)
    assert det.update(10.0, e)  # warm-up over: the calibrated threshold
    assert det.h_gyro == cal.threshold["gyro"]
    plain = Detector(cal)
    assert plain.update(0.0, e)


def test_isolation_says_ambiguous_with_its_candidates():
    """Wheel residuals 2:1 are neither one wheel (3:1) nor clearly both (under 1.5:1):
    with both_ratio the isolator says ambiguous and names the candidates; without it
    (the default) it says both, as before."""
    r, R = ROBOT.wheel_radius_m, ROBOT.half_track_m
    dl, dr = 1.0, 0.5  # rad/s on each wheel
    dv, dw = r * (dl + dr) / 2, r * (dl - dr) / (2 * R)
    for both_ratio, expect in ((None, VELOCITY_CHANNELS["both"]),
                               (1.5, VELOCITY_CHANNELS["ambiguous"])):
        iso = Isolator(ROBOT, 0.0, both_ratio=both_ratio)
        for k in range(40):
            iso.add(k * 1e-3, dv, dw, 0.0, 0.0)
        rep = iso.report()
        assert rep["isolation_channel"] == expect
    assert rep["isolation_candidates"] == [VELOCITY_CHANNELS["both"], VELOCITY_CHANNELS["left"]]
    iso = Isolator(ROBOT, 0.0, both_ratio=1.5)
    dl, dr = 1.1, 0.9  # 1.2 : 1 is both
    for k in range(40):
        iso.add(k * 1e-3, r * (dl + dr) / 2, r * (dl - dr) / (2 * R), 0.0, 0.0)
    assert iso.report()["isolation_channel"] == VELOCITY_CHANNELS["both"]


def test_a_one_wheel_verdict_must_hold_its_class_or_it_is_ambiguous():
    """An onset transient passing through one wheel's pattern (left 7x right for 30 ms,
    then both alike, as case2_lidar_radius_minus2 showed at 8.01 s) is not a left-wheel
    fault: with both_ratio the verdict waits confirm_s and says ambiguous; a left wheel
    that stays left is confirmed; without both_ratio the first verdict stands (as before)."""
    r, R = ROBOT.wheel_radius_m, ROBOT.half_track_m

    def feed(iso, pattern):
        for k, (dl, dr) in enumerate(pattern):
            iso.add(k * 1e-3, r * (dl + dr) / 2, r * (dl - dr) / (2 * R), 0.0, 0.0)
        return iso.report()

    onset = [(1.1, 0.15)] * 30 + [(1.0, 0.9)] * 600
    rep = feed(Isolator(ROBOT, 0.0, both_ratio=1.5), onset)
    assert rep["isolation_channel"] == VELOCITY_CHANNELS["ambiguous"]
    assert rep["isolation_candidates"] == [VELOCITY_CHANNELS["both"], VELOCITY_CHANNELS["left"]]
    assert rep["isolation_time_s"] == 0.0
    rep = feed(Isolator(ROBOT, 0.0, both_ratio=1.5), [(1.1, 0.15)] * 700)
    assert rep["isolation_channel"] == VELOCITY_CHANNELS["left"]
    rep = feed(Isolator(ROBOT, 0.0), onset)
    assert rep["isolation_channel"] == VELOCITY_CHANNELS["left"]


def _run(sc, ctrl="ftc_obs", duration=7.0):
    from wmr_hil.run.runner import run_scenario
    return run_scenario(sc, ctrl, "reference", duration_s=duration).observer


@pytest.mark.slow
def test_calibration_converges_where_the_uncalibrated_robot_alarms():
    """Both wheels 2 % larger, before case 2's fault: without calibration the detector
    fires before the evaluation starts (now scored) and the controller sits in fault
    mode; with it, no alarm, and the radii are within 0.2 % (the observable v and omega
    scales too) within seconds."""
    sc = load_scenario(SCENARIOS / "case2_lidar_radius_plus2.toml")
    o = _run(sc)
    assert o["false_alarms"] == 0 and o["false_alarms_before_evaluation"] == 0
    assert o["fault_mode_without_fault_s"] == 0.0
    cal = o["odometry_calibration"]
    for k in ("wheel_radius_left_m", "wheel_radius_right_m", "v_scale", "omega_scale"):
        c = cal["convergence"][k]
        assert c["final_error_frac"] < 0.002 and c["converged_s"] is not None and c["converged_s"] < 5.0
    raw = read_toml(SCENARIOS / "case2_lidar_radius_plus2.toml", "scenario")
    raw["estimator"]["calibrate"] = False
    o = _run(scenario_from_data(raw, SCENARIOS / "case2_lidar_radius_plus2.toml"))
    assert o["false_alarms_before_evaluation"] + o["false_alarms"] >= 1
    assert o["fault_mode_without_fault_s"] > 1.0
    assert "odometry_calibration" not in o


@pytest.mark.slow
@pytest.mark.parametrize("name, lam", [("case2_lidar_noise_half", 0.25),
                                        ("case2_lidar_noise_double", 4.0)])
def test_adaptive_noise_learns_a_mis_specified_sigma(name, lam):
    """The truth at 0.5x and 2x the datasheet sigma: the estimator's variance scales
    approach 0.25 and 4 before the fault, and no alarm is raised on the way."""
    from wmr_hil.run.loop import run_loop
    from wmr_hil.run.runner import _set_up, build_metrics
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    link, ctrl, _rec, _d, opts, layer = _set_up(sc, "ftc_obs", "reference", None, None, 7.9,
                                               False, None, {}, record_format="csv")
    run_loop(link, ctrl, layer, sc.dt_s, 7.9, build_metrics(sc), **opts)
    assert ctrl.detector.episodes == []
    assert ctrl.est.lam_pose == pytest.approx(lam, rel=0.2)
    assert ctrl.est.lam_gyro == pytest.approx(lam, rel=0.2)
