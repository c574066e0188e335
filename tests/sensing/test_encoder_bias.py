"""Detecting an encoder bias with a margin by design, not at a knife edge.

Ideal sensing (the threshold detector, wmr_hil/control/metrics.py): a bias b on the left encoder
is seen by the observer as Δv = r b / 2, Δω = r b / (2 R), to which its estimate converges
exactly; the catalogue's 0.5 rad/s is Δω = 0.05 rad/s, the smallest yaw-rate loss to be
caught, and with the threshold *at* 0.05 the crossing was left to rounding (8.132 s here,
8.130 s on another plant). The threshold is now that size over ``detect_margin`` (2): a
bias of the size to be caught settles at twice the threshold and is crossed
ln(m / (m - 1)) / k_FO after the onset.

Real sensing (the chi^2 detector, wmr_hil/sensing/detection.py): the bias shifts the gyro
innovation by r b / (2 R) at once; one gyro sample flags it when
|b| > (2 R / r) sqrt(threshold S) (``min_detectable_wheel_bias``), the threshold from the
false-alarm target, S the innovation variance from the sensor model."""

import math

import pytest

from conftest import SCENARIOS
from wmr_hil.config.scenario import read_toml, scenario_from_data
from wmr_hil.sensing.detection import min_detectable_wheel_bias
from wmr_hil.run.runner import run_scenario

ONSET = 8.0


def encoder_bias(bias, *, seed=1, sensors=None, robot=None, duration=10.0):
    p = SCENARIOS / "encoder_bias.toml"
    raw = read_toml(p, "scenario")
    raw["seed"], raw["duration_s"] = seed, duration
    if robot is not None:
        raw["robot"] = robot
    if bias is None:
        raw["faults"] = []
    else:
        assert raw["faults"][0]["channel"] == "wheel_left_radps"
        raw["faults"][0]["value"] = bias
    sc = scenario_from_data(raw, p, None, None)
    return sc.with_sensors(sensors) if sensors else sc


# -- ideal sensing: the threshold detector ---------------------------------------------------

@pytest.mark.parametrize("robot", [None, "../robot_realistic.toml"])
@pytest.mark.parametrize("bias", [0.5, -0.5, 0.75, 1.0, -2.0])
def test_ideal_detection_of_a_bias_of_the_size_to_catch_has_its_margin(bias, robot):
    sc = encoder_bias(bias, robot=robot)
    ev = sc.model.evaluation
    spec = sc.controller("ftc")
    r, R = spec.model.wheel_radius_m, spec.model.half_track_m
    dw = r * abs(bias) / (2 * R)
    assert dw >= ev.detect_domega_radps - 1e-15  # at least the size to be caught
    res = run_scenario(sc, "ftc", "reference")
    o = res.observer
    # the estimate settles at the fault: detect_margin times the threshold, or more
    thr_w = ev.detect_domega_radps / ev.detect_margin
    assert o["rmse_domega_estimate_radps"] == pytest.approx(dw, rel=1e-3)
    assert o["rmse_domega_estimate_radps"] / thr_w >= ev.detect_margin * (1 - 1e-3)
    # crossed when the first-order estimate dw (1 - e^-kt) passes the threshold
    t_cross = -math.log(1 - thr_w / dw) / spec.k_fo
    assert 0 < o["detection_delay_s"] <= t_cross + 2 * sc.dt_s, (o["detection_delay_s"], t_cross)
    assert o["false_alarms"] == 0 and o["missed_detections"] == 0
    assert o["isolation_channel"] == "left wheel speed (slip or encoder)"


def test_ideal_detection_does_not_fire_below_its_threshold():
    """A bias whose Δω is under the threshold (0.2 rad/s: 0.02 < 0.025 rad/s) and whose Δv
    is too (0.01 < 0.025 m/s) is not detected: the threshold is where the derivation puts
    it, not lower; and no fault, no alarm."""
    res = run_scenario(encoder_bias(0.2), "ftc", "reference")
    assert res.observer["fault_detection_time_s"] is None
    assert res.observer["missed_detections"] == 1
    res = run_scenario(encoder_bias(None), "ftc", "reference")
    assert res.observer["fault_detection_time_s"] is None and res.observer["false_alarms"] == 0


#: seed 1 in the default tier, seeds 2 and 3 in the slow tier
SEEDS = (1, pytest.param(2, marks=pytest.mark.slow), pytest.param(3, marks=pytest.mark.slow))


# -- real sensing: the chi^2 detector --------------------------------------------------------

@pytest.fixture(scope="module")
def b_min():
    """The smallest bias one gyro sample flags, per preset, from a fault-free run."""
    out = {}
    for sensors in ("lidar", "mocap"):
        sc = encoder_bias(None, sensors=sensors, duration=6.0)
        res = run_scenario(sc, "ftc_obs", "reference")
        o = res.observer
        b = o["encoder_bias_detectable_radps"]
        # the derivation from the sensor model alone: S is at least the gyro's variance
        # plus the encoders' quantisation over the gyro interval (the filter's own
        # uncertainty adds a little)
        gyro, enc = sc.sensors.gyro, sc.sensors.encoders
        model = sc.controller("ftc_obs").model
        r, R = model.wheel_radius_m, model.half_track_m
        q = 2 * math.pi / enc.counts_per_rev
        per_wheel = q * q / 6 + 2 * (enc.noise_counts * q) ** 2
        s_floor = gyro.sigma_radps ** 2 + 2 * per_wheel * (r / (2 * R)) ** 2 * gyro.rate_hz ** 2
        floor = min_detectable_wheel_bias(o["calibration"]["tests"]["gyro"]["threshold"],
                                          s_floor, r, R)
        assert floor <= b <= 1.05 * floor, (sensors, b, floor)
        out[sensors] = b
    return out


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("sensors", ["lidar", "mocap"])
@pytest.mark.parametrize("k", [1.5, -2.0, 4.0])
def test_chi2_detects_a_bias_over_its_detectable_size_at_once(b_min, sensors, seed, k):
    """k times the detectable bias: the NIS is k^2 times the threshold before noise; the
    gyro test fires within two of its samples (10 ms at 200 Hz), on every seed."""
    bias = k * b_min[sensors]
    res = run_scenario(encoder_bias(bias, seed=seed, sensors=sensors), "ftc_obs", "reference")
    o = res.observer
    assert o["detected_by"] == "gyro", (bias, o["detected_by"])
    assert 0 <= o["detection_delay_s"] <= 0.0101, (bias, o["detection_delay_s"])
    assert o["false_alarms_per_hour"] == 0 and o["missed_detections"] == 0


@pytest.mark.parametrize("seed", SEEDS)
def test_the_catalogue_bias_is_well_over_the_detectable_size(b_min, seed):
    """encoder_bias's 0.5 rad/s on lidar: 2.7 times the detectable bias (NIS about 7 times
    the threshold), detected by the gyro within 10 ms; half the detectable size is not
    flagged by the gyro at once (its NIS a quarter of the threshold before noise)."""
    assert 0.5 / b_min["lidar"] > 2.5
    o = run_scenario(encoder_bias(0.5, seed=seed, sensors="lidar"), "ftc_obs",
                     "reference").observer
    assert o["detected_by"] == "gyro" and o["detection_delay_s"] <= 0.0101
    o = run_scenario(encoder_bias(0.5 * b_min["lidar"], seed=seed, sensors="lidar"), "ftc_obs",
                     "reference").observer
    assert o["fault_detection_time_s"] is None or o["detection_delay_s"] > 0.05, o["detected_by"]
