"""A plant robot other than the controllers' model (issue 24, wmr_hil/seam/plant_robot.py):
[plant_robot] in a scenario, --plant-robot FILE, each wheel's radius at the seam (exact
for the rigid-body plant), the refusal where an FMU cannot be given a field, and the
campaign's field path."""

from dataclasses import replace

import pytest

from conftest import SCENARIOS
from wmr_hil.config.scenario import load_scenario, scenario_from_data
from wmr_hil.config.inputs import read_toml
from wmr_hil.control.kinematics import Kinematics
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.exceptions import ConfigError, LinkConfigError
from wmr_hil.run.sensing import check_plant
from wmr_hil.seam.link import PlantParameters
from wmr_hil.seam.plant_robot import PlantRobot, WheelRadii
from wmr_hil.seam.reference import ReferencePlantLink

TORQUES = [(2.0, 1.0), (1.5, 1.5), (-0.5, 1.0)] * 100  # 300 ticks, turning both ways


def _run(link, dt=1e-3):
    link.start()
    return [link.exchange(tl, tr, dt) for tl, tr in TORQUES]


def test_equal_radii_at_the_seam_are_a_plant_with_those_wheels():
    """Both wheels 2 % larger through WheelRadii on a plant of the model's radius: the same
    trajectory and wheel speeds as a plant built with the larger radius (to rounding)."""
    model = RobotParams()
    big = replace(model, wheel_radius_m=0.102)
    wrapped = _run(WheelRadii(ReferencePlantLink(model, InitialState()), 1.02, 1.02))
    native = _run(ReferencePlantLink(big, InitialState()))
    for a, b in zip(wrapped, native):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
    # and not the model's plant: the mismatch is there
    plain = _run(ReferencePlantLink(model, InitialState()))
    assert abs(plain[-1].x_m - native[-1].x_m) > 1e-4


def test_unequal_radii_keep_the_kinematics_of_the_wheels_the_plant_has():
    """Left 2 % larger, right 2 % smaller: the reported wheel speeds are those of wheels of
    those radii (v = (r_l w_l + r_r w_r) / 2, omega = (r_l w_l - r_r w_r) / 2R: the
    paper's sign); the model's kinematics would read them wrongly."""
    model = RobotParams()
    rl, rr = 0.102, 0.098
    out = _run(WheelRadii(ReferencePlantLink(model, InitialState()), rl / 0.1, rr / 0.1))
    R = model.half_track_m
    for m in out:
        assert (rl * m.wheel_left_radps + rr * m.wheel_right_radps) / 2 == pytest.approx(m.v_mps, abs=1e-12)
        assert (rl * m.wheel_left_radps - rr * m.wheel_right_radps) / (2 * R) == pytest.approx(
            m.omega_radps, abs=1e-12)
    v_model, _ = Kinematics.of(model).body(out[-1].wheel_left_radps, out[-1].wheel_right_radps)
    assert abs(v_model - out[-1].v_mps) > 1e-3 * abs(out[-1].v_mps)


def test_plant_robot_table_and_file(tmp_path):
    raw = read_toml(SCENARIOS / "case2_lidar.toml", "scenario")
    raw["plant_robot"] = {"wheel_radius_left_m": 0.102, "half_track_m": 0.51, "mass_kg": 18.0}
    sc = scenario_from_data(raw, SCENARIOS / "case2_lidar.toml")
    pr = sc.plant_robot
    assert (pr.wheel_radius_left_m, pr.wheel_radius_right_m) == (0.102, 0.1)
    assert pr.robot.half_track_m == 0.51 and pr.robot.mass_kg == 18.0
    assert pr.robot.wheel_radius_m == sc.robot.wheel_radius_m  # the wheels' own are the seam's
    assert pr.scales(sc.robot) == pytest.approx((1.02, 1.0))
    assert set(pr.differences(sc.robot)) == {"wheel_radius_left_m", "half_track_m", "mass_kg"}
    # --plant-robot FILE replaces the table; a robot file is one (both radii from it)
    f = tmp_path / "plant.toml"
    f.write_text("wheel_radius_m = 0.098\nmass_kg = 15.0\n")
    sc2 = load_scenario(SCENARIOS / "case2_lidar.toml", plant_robot_path=f)
    assert sc2.plant_robot.scales(sc2.robot) == pytest.approx((0.98, 0.98))
    assert load_scenario(SCENARIOS / "case2_lidar.toml").plant_robot is None
    raw["plant_robot"] = {"wheel_radius_left_m": -0.1, "track": 1.0}
    with pytest.raises(ConfigError) as e:
        scenario_from_data(raw, SCENARIOS / "case2_lidar.toml")
    text = str(e.value)
    assert "plant_robot.wheel_radius_left_m" in text and "plant_robot.track" in text


class _FmuLike(ReferencePlantLink):
    def parameters(self):
        return PlantParameters(frozenset({"mass_kg", "inertia_kgm2"}), "mapping.toml")


def test_a_plant_that_cannot_be_given_a_field_is_refused():
    raw = read_toml(SCENARIOS / "case2_lidar.toml", "scenario")
    raw["plant_robot"] = {"mass_kg": 18.0, "wheel_radius_left_m": 0.102}
    sc = scenario_from_data(raw, SCENARIOS / "case2_lidar.toml")
    check_plant(sc, _FmuLike(RobotParams(), InitialState()), "fmu")  # mass mapped, radii at the seam
    raw["plant_robot"] = {"half_track_m": 0.51}
    sc = scenario_from_data(raw, SCENARIOS / "case2_lidar.toml")
    with pytest.raises(LinkConfigError, match=r"plant_robot: half_track_m = 0\.51 .*mapping\.toml"):
        check_plant(sc, _FmuLike(RobotParams(), InitialState()), "fmu")


def test_a_campaign_can_sweep_the_plant_robot():
    from wmr_hil.campaign.paths import check_path, parse_path, set_path
    from wmr_hil.config.models import ScenarioModel
    raw = read_toml(SCENARIOS / "case2_lidar.toml", "scenario")
    parts = parse_path("plant_robot.wheel_radius_left_m")
    assert check_path(ScenarioModel, raw, parts) is None
    set_path(raw, parts, 0.098)
    assert scenario_from_data(raw, SCENARIOS / "x.toml").plant_robot.wheel_radius_left_m == 0.098
    assert "no field" in check_path(ScenarioModel, raw, parse_path("plant_robot.radius"))


def test_plant_robot_of_defaults():
    model = RobotParams()
    pr = PlantRobot.of(model)
    assert pr.scales(model) is None and pr.differences(model) == {}
