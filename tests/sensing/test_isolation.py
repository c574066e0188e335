"""The fault isolator (wmr_hil/sensing/isolation.py) on a robot with friction: friction is a torque
deficit the drives always have, not a fault; the true faults are still named.

Before the isolator added the model's expected friction to the torque residual, a
fault-free ``case1_realistic`` run named "both drive torques" at 5.0 s (the evaluation
start): on the circle F_hat holds the whole friction torque, 0.365 N m per wheel, 100 % of
the torque asked. ``test_without_the_model_friction_the_isolator_calls_friction_a_fault``
keeps that failure visible."""

import dataclasses

import pytest

from conftest import SCENARIOS
from wmr_hil.config.scenario import read_toml, scenario_from_data
from wmr_hil.sensing.isolation import Isolator
from wmr_hil.seam.link import make_link
from wmr_hil.run.runner import run_scenario

#: seed 1 in the default tier, seeds 2 and 3 in the slow tier
SEEDS = (1, pytest.param(2, marks=pytest.mark.slow), pytest.param(3, marks=pytest.mark.slow))


def scenario(name, *, seed=None, sensors=None, robot=None, faults=True, duration=None):
    p = SCENARIOS / f"{name}.toml"
    raw = read_toml(p, "scenario")
    if seed is not None:
        raw["seed"] = seed
    if robot is not None:
        raw["robot"] = robot
    if not faults:
        raw["faults"] = []
    if duration is not None:
        raw["duration_s"] = duration
    sc = scenario_from_data(raw, p, None, None)
    return sc.with_sensors(sensors) if sensors else sc


def steady_circle_inputs(model, w_l=16.5, w_r=13.5):
    """F_hat on case 1's circle at steady state: the friction torque, seen as a deficit
    (the rigid-body model asks no torque to cruise): F = A (-f)."""
    iso = Isolator(model, 0.0)
    fl, fr = iso.friction(w_l), iso.friction(w_r)
    r, R, m, I = model.wheel_radius_m, model.half_track_m, model.mass_kg, model.inertia_kgm2
    Fv = -(fl + fr) / (r * m)
    Fw = -R * (fl - fr) / (r * I)
    return Fv, Fw, fl, fr


def test_expected_friction_is_the_plants_law(case1):
    sc = scenario("case1_realistic")
    model = sc.controller("ipid").model
    iso = Isolator(model, 0.0)
    w = 16.5
    b, tc, ws = (model.wheel_viscous_friction_nms, model.wheel_coulomb_friction_nm,
                 model.coulomb_smoothing_radps)
    assert iso.friction(w) == pytest.approx(b * w + tc * w / (w * w + ws * ws) ** 0.5, rel=1e-15)
    assert iso.friction(0.0) == 0.0 and iso.friction(-w) == -iso.friction(w)
    assert iso.friction(w) == pytest.approx(0.365, abs=1e-4)  # 0.165 viscous + 0.2 Coulomb
    # Table 1's robot has none: the residual stays A^-1 F_hat exactly
    assert Isolator(case1.controller("ipid").model, 0.0).friction(w) == 0.0


def test_without_the_model_friction_the_isolator_calls_friction_a_fault():
    model = scenario("case1_realistic").controller("ipid").model
    Fv, Fw, fl, fr = steady_circle_inputs(model)
    with_model = Isolator(model, 0.0)
    frictionless = Isolator(dataclasses.replace(model, wheel_viscous_friction_nms=0.0,
                                                wheel_coulomb_friction_nm=0.0), 0.0)
    for k in range(100):  # 100 ms of the steady circle: torque asked = the friction
        t = k * 1e-3
        for iso in (with_model, frictionless):
            iso.add(t, 0.0, 0.0, Fv, Fw, fl, fr, 16.5, 13.5)
    assert with_model.report()["isolation_channel"] is None
    assert frictionless.report()["isolation_channel"] == "both drive torques"
    # a 50 % loss of the left drive: it asks twice the torque, half is lost
    lost = Isolator(model, 0.0)
    r, m, I, R = model.wheel_radius_m, model.mass_kg, model.inertia_kgm2, model.half_track_m
    dl = -0.5 * 2 * fl - fl  # deficit: half of 2 fl, plus the friction
    Fv2, Fw2 = (dl - fr) / (r * m), R * (dl + fr) / (r * I)
    for k in range(100):
        lost.add(k * 1e-3, 0.0, 0.0, Fv2, Fw2, 2 * fl, fr, 16.5, 13.5)
    rep = lost.report()
    assert rep["isolation_channel"] == "left drive torque" and rep["isolation_time_s"] == 0.0


@pytest.mark.parametrize("controller", ["ipid", "ftc"])
def test_fault_free_run_with_friction_isolates_nothing(controller):
    res = run_scenario(scenario("case1_realistic"), controller, "reference")
    o = res.observer
    assert res.completed
    assert o["isolation_channel"] is None and o["isolation_torque"] is None
    assert o["isolation_velocity"] is None
    if controller == "ftc":
        assert o["false_alarms"] == 0 and o["fault_detection_time_s"] is None


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("sensors", ["lidar", "mocap"])
def test_fault_free_friction_run_isolates_nothing_over_noise_seeds(sensors, seed):
    res = run_scenario(scenario("case1_realistic", seed=seed, sensors=sensors, duration=20.0),
                       "ftc_obs", "reference")
    o = res.observer
    assert o["isolation_channel"] is None, (sensors, seed, o["isolation_torque"])
    assert o["false_alarms_per_hour"] == 0 and o["fault_detection_time_s"] is None


@pytest.mark.parametrize("name,scale", [("case1_realistic", 0.8), ("case1_realistic", 1.2),
                                        ("wheel_half_torque", 0.9), ("wheel_half_torque", 1.1)])
def test_friction_off_the_model_is_no_fault(name, scale):
    """The plant's friction away from what the controller's model expects: no isolation.
    On the circle (steady torque) 20 % off; on the figure-eight (torque asked all the
    time, the F_hat window and the motor lag add to the residual when the inertial torque
    crosses zero) 10 % off: its residual peaks at 0.74 of the threshold there, and at
    +20 % it does cross it (1.21 at 21.3 s; docs/faults.md)."""
    def plant_off(plant, robot, **kw):
        robot = dataclasses.replace(
            robot, wheel_viscous_friction_nms=scale * robot.wheel_viscous_friction_nms,
            wheel_coulomb_friction_nm=scale * robot.wheel_coulomb_friction_nm)
        return make_link(plant, robot=robot, **kw)
    sc = (scenario(name, duration=20.0) if name == "case1_realistic"
          else scenario(name, robot="../robot_realistic.toml", faults=False))
    res = run_scenario(sc, "ipid", "reference", link_factory=plant_off)
    assert res.observer["isolation_channel"] is None, res.observer["isolation_torque"]


def test_torque_faults_with_friction_are_isolated_on_their_drive():
    res = run_scenario(scenario("circle_half_torque_realistic", duration=12.0), "ipid",
                       "reference")
    o = res.observer
    assert o["isolation_channel"] == "left drive torque"
    assert 8.0 <= o["isolation_time_s"] <= 8.05
    realistic = "../robot_realistic.toml"
    res = run_scenario(scenario("wheel_half_torque", robot=realistic, duration=12.0), "ipid",
                       "reference")
    assert res.observer["isolation_channel"] == "left drive torque"
    assert 8.0 <= res.observer["isolation_time_s"] <= 8.1
    res = run_scenario(scenario("wheel_stuck", robot=realistic, duration=12.0), "ipid",
                       "reference")
    assert res.observer["isolation_channel"] == "right drive torque"
    assert 8.0 <= res.observer["isolation_time_s"] <= 8.1
    # a fault-free figure-eight with friction: nothing
    res = run_scenario(scenario("wheel_half_torque", robot=realistic, faults=False), "ipid",
                       "reference")
    assert res.observer["isolation_channel"] is None


def test_velocity_and_sensor_faults_with_friction_are_isolated_as_before():
    realistic = "../robot_realistic.toml"
    res = run_scenario(scenario("encoder_bias", robot=realistic, duration=12.0), "ftc",
                       "reference")
    assert res.observer["isolation_channel"] == "left wheel speed (slip or encoder)"
    assert 8.0 <= res.observer["isolation_time_s"] <= 8.02
    res = run_scenario(scenario("case2", robot=realistic, duration=12.0), "ftc", "reference")
    assert res.observer["isolation_channel"] == "both wheel speeds (body velocity)"
    assert 8.0 <= res.observer["isolation_time_s"] <= 8.02


@pytest.mark.parametrize("seed", SEEDS)
def test_torque_fault_with_friction_isolated_over_noise_seeds(seed):
    res = run_scenario(scenario("circle_half_torque_realistic", seed=seed, sensors="lidar",
                                duration=12.0), "ftc_obs", "reference")
    o = res.observer
    assert o["isolation_channel"] == "left drive torque", (seed, o["isolation_torque"])
    # the noisy F_hat (on the estimated velocity) needs longer to hold over threshold
    assert 8.0 <= o["isolation_time_s"] <= 8.5
