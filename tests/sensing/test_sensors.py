"""Sensor models (wmr_hil/sensing/sensors.py): multirate timing, latency, encoder quantisation,
the gyro, seeds, presets and the [sensors] table."""

import math
from dataclasses import replace

import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.config.scenario import load_scenario
from wmr_hil.exceptions import ConfigError
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlant
from wmr_hil.sensing.sensors import (PRESETS, EncoderSpec, GyroSpec, PoseSourceSpec, SensorModel,
                             SensorSpec)

ROBOT = RobotParams()
DT = 1e-3


def _drive(spec, n=400, tau=(0.8, 0.3)):
    """A plant under constant torques, sensed: (true measurements, sensed readings)."""
    plant = ReferencePlant(ROBOT, InitialState())
    sm = SensorModel(spec, ROBOT, DT)
    true, out = [plant.measurement()], [sm.start(plant.measurement())]
    for _ in range(n):
        plant.step(*tau, DT)
        m = plant.measurement()
        true.append(m)
        out.append(sm.sense(m))
    return true, out


def test_pose_samples_at_their_rate_delivered_latency_later_with_their_stamp():
    spec = SensorSpec("t", PoseSourceSpec(rate_hz=20.0, latency_s=0.030), EncoderSpec(), None,
                      ideal=False)
    true, out = _drive(spec)
    stamps = sorted({o.pose_t_s for o in out if o.pose_t_s > -math.inf})
    assert stamps == pytest.approx([k * 0.05 for k in range(len(stamps))])
    assert len(stamps) == 8  # 0 .. 0.35 s delivered by 0.4 s
    for k, o in enumerate(out):
        t = k * DT
        # the latest sample taken at least 30 ms ago (to the tick)
        due = [s for s in stamps if s + 0.030 <= t + 1e-9]
        assert o.pose_t_s == (due[-1] if due else -math.inf)
        if due:  # no noise: exactly the true pose at the stamp
            src = true[round(due[-1] / DT)]
            assert (o.x_m, o.y_m) == (src.x_m, src.y_m)


def test_encoder_counts_are_quantised_and_do_not_accumulate_error():
    N = 4096
    spec = SensorSpec("t", None, EncoderSpec(counts_per_rev=N), None, ideal=False)
    true, out = _drive(spec, n=1000)
    q = 2 * math.pi / (N * DT)  # one count per tick, as a wheel speed
    phi = 0.0
    counts = 0
    for k in range(1, len(out)):
        wl = out[k].wheel_left_radps
        assert wl / q == pytest.approx(round(wl / q), abs=1e-9)  # whole counts per tick
        counts += round(wl / q)
        phi += 0.5 * (true[k - 1].wheel_left_radps + true[k].wheel_left_radps) * DT
        # the summed counts are the true angle, floored: within one count, never drifting
        assert 0 <= phi * N / (2 * math.pi) - counts < 1.0
    # v and omega follow from the quantised wheel speeds with the robot geometry
    o = out[-1]
    assert o.v_mps == pytest.approx(0.1 * (o.wheel_left_radps + o.wheel_right_radps) / 2)
    assert o.omega_radps == pytest.approx(0.1 * (o.wheel_left_radps - o.wheel_right_radps) / 1.0)


def test_ideal_encoders_pass_the_wheel_speeds_through():
    spec = SensorSpec("t", None, EncoderSpec(), None, ideal=False)
    true, out = _drive(spec, n=50)
    assert all(o.wheel_left_radps == m.wheel_left_radps for o, m in zip(out, true))


def test_gyro_reports_the_mean_yaw_rate_over_its_interval_plus_bias():
    spec = SensorSpec("t", None, EncoderSpec(), GyroSpec(rate_hz=200.0, bias_radps=0.01),
                      ideal=False)
    true, out = _drive(spec, n=400)
    stamps = sorted({o.gyro_t_s for o in out if o.gyro_t_s > -math.inf})
    assert stamps == pytest.approx([0.005 * (k + 1) for k in range(len(stamps))])
    for o in out:
        if o.gyro_t_s > -math.inf and o.t_s == o.gyro_t_s:
            k = round(o.t_s / DT)
            mean = (true[k].theta_rad - true[k - 5].theta_rad) / 0.005
            assert o.gyro_radps == pytest.approx(mean + 0.01, abs=1e-12)


def test_noise_has_the_configured_sigma_and_is_seeded():
    spec = SensorSpec("t", PoseSourceSpec(rate_hz=1000.0, sigma_xy_m=0.01,
                                          sigma_theta_rad=0.02), EncoderSpec(),
                      GyroSpec(rate_hz=1000.0, sigma_radps=0.003), seed=3, ideal=False)
    true, out = _drive(spec, n=4000, tau=(0.0, 0.0))  # at rest: the error is the noise
    ex = [o.x_m - m.x_m for o, m in zip(out[1:], true[1:])]
    et = [o.theta_rad for o in out[1:]]
    eg = [o.gyro_radps for o in out[2:]]

    def sd(xs):
        mu = sum(xs) / len(xs)
        return math.sqrt(sum((x - mu) ** 2 for x in xs) / (len(xs) - 1))

    assert sd(ex) == pytest.approx(0.01, rel=0.05)
    assert sd(et) == pytest.approx(0.02, rel=0.05)
    assert sd(eg) == pytest.approx(0.003, rel=0.05)
    _, again = _drive(spec, n=4000, tau=(0.0, 0.0))
    assert [o.x_m for o in again] == [o.x_m for o in out]
    _, other = _drive(replace(spec, seed=4), n=4000, tau=(0.0, 0.0))
    assert [o.x_m for o in other] != [o.x_m for o in out]


def test_outliers_appear_at_their_probability():
    spec = SensorSpec("t", PoseSourceSpec(rate_hz=1000.0, sigma_xy_m=0.001,
                                          outlier_probability=0.05, outlier_sigma_m=0.5),
                      EncoderSpec(), None, seed=1, ideal=False)
    true, out = _drive(spec, n=4000, tau=(0.0, 0.0))
    big = sum(1 for o, m in zip(out[1:], true[1:]) if abs(o.x_m - m.x_m) > 0.02)
    assert 0.03 * 4000 < big < 0.07 * 4000


def test_presets_by_name():
    assert PRESETS["ideal"].ideal
    lidar, mocap = PRESETS["lidar"].pose, PRESETS["mocap"].pose
    assert (lidar.rate_hz, lidar.latency_s, lidar.sigma_xy_m) == (20.0, 0.030, 0.01)
    assert lidar.sigma_theta_rad == pytest.approx(math.radians(1.0))
    assert (mocap.rate_hz, mocap.latency_s, mocap.sigma_xy_m) == (100.0, 0.005, 0.001)
    assert mocap.sigma_theta_rad == pytest.approx(math.radians(0.5))
    assert PRESETS["odometry_only"].pose is None and PRESETS["odometry_only"].gyro is None


def _scenario(tmp_path, table: str, base: str = "case2"):
    text = (SCENARIOS / f"{base}.toml").read_text() + "\n" + table
    p = tmp_path / "s.toml"
    p.write_text(text)
    return load_scenario(p, robot_path=SCENARIOS.parent / "robot.toml",
                         controllers_path=SCENARIOS.parent / "controllers.toml")


def test_sensors_table_preset_with_overrides_and_seed(tmp_path):
    sc = _scenario(tmp_path, '[sensors]\npreset = "lidar"\n[sensors.pose]\nlatency_s = 0.05\n'
                             '[sensors.gyro]\nenabled = false\n')
    assert sc.sensors.pose.latency_s == 0.05 and sc.sensors.pose.rate_hz == 20.0
    assert sc.sensors.gyro is None and not sc.sensors.ideal
    assert sc.sensors.seed == 500  # scenario seed 0: 0 * 1000 + 500
    sc2 = _scenario(tmp_path, '[sensors]\npreset = "mocap"\nseed = 9\n')
    assert sc2.sensors.seed == 9 and sc2.sensors.name == "mocap"


def test_sensors_table_errors_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match="sensors.preset: unknown 'radar'"):
        _scenario(tmp_path, '[sensors]\npreset = "radar"\n')
    with pytest.raises(ConfigError, match="sensors.pose: preset 'ideal'"):
        _scenario(tmp_path, '[sensors]\npreset = "ideal"\n[sensors.pose]\nrate_hz = 10.0\n')
    with pytest.raises(ConfigError, match="sensors.gyro: needs rate_hz"):
        _scenario(tmp_path, '[sensors]\n[sensors.gyro]\nsigma_radps = 0.01\n')
    with pytest.raises(ConfigError, match="sensors.pose.latency_s: must be < estimator.history_s"):
        _scenario(tmp_path, '[sensors]\npreset = "lidar"\n[sensors.pose]\nlatency_s = 0.5\n')
    with pytest.raises(ConfigError, match="sensors.pose.sigma_xy_m"):
        _scenario(tmp_path, '[sensors]\npreset = "lidar"\n[sensors.pose]\nsigma_xy_m = -1.0\n')


def test_sensors_override_from_the_cli(tmp_path):
    import json
    code, out, err = run_cli("run", str(SCENARIOS / "case2.toml"), "--plant", "reference",
                             "--controller", "ftc_obs", "--duration", "9.0", "--sensors", "mocap",
                             "--json", str(tmp_path / "r.json"))
    assert code == 0, err
    assert "sensors: mocap: pose 100 Hz, 5 ms" in out
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["controllers"]["ftc_obs"]["fault_detection_time_s"] is not None
    code, out, err = run_cli("run", str(SCENARIOS / "case2.toml"), "--plant", "reference",
                             "--sensors", "sonar")
    assert code == 2 and "--sensors" in err


def test_ideal_sensing_is_todays_run_bit_for_bit(tmp_path, case2, case2_runs):
    """No [sensors], or preset "ideal": no sensor model, no estimator, the paper's
    controllers on the true state; the runs are identical, and equal to the figures of
    the first stage (case 2, reference plant)."""
    from wmr_hil.control.controllers import Controller
    from wmr_hil.seam.faults import FaultLayer
    from wmr_hil.sensing.fused import FusedController
    from wmr_hil.seam.reference import ReferencePlantLink
    from wmr_hil.run.runner import run_scenario
    from wmr_hil.run.sensing import build_controller, sensor_model
    ideal = _scenario(tmp_path, '[sensors]\npreset = "ideal"\n')
    assert ideal.sensors.ideal and case2.sensors.ideal
    for name in ("pid", "ipid", "ftc"):
        spec = ideal.controller(name)
        assert sensor_model(ideal, spec) is None
        layer = FaultLayer(ReferencePlantLink(ideal.robot, ideal.initial), ideal.faults,
                           ideal.dt_s, spec.model)
        ctrl = build_controller(ideal, spec, layer)
        assert type(ctrl) is Controller and not isinstance(ctrl, FusedController)
    first_stage = {"pid": 0.055815534113902165, "ipid": 0.05766403281291733,
                   "ftc": 0.0007244550919653111}
    for name, value in first_stage.items():
        a = case2_runs[name]  # run_scenario(case2, name, "reference"), shared (recorded)
        b = run_scenario(ideal, name, "reference")
        assert a.metrics == b.metrics and a.observer["fault_detection_time_s"] == \
            b.observer["fault_detection_time_s"]
        assert a.metrics["rmse_position_after_fault_m"] == pytest.approx(value, rel=1e-12)
