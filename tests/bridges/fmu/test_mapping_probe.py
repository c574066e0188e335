"""The wrong-mapping catalogue: a plant mapping checked against the plant's own motion at
start (bridges/fmu/probe.py). Each wrong mapping of the two third-party plants is refused
before the run uses a measurement (exit 2), naming the mapping field and the likely cause;
``wmr-hil validate`` says the same."""

from __future__ import annotations

import copy
import math
import tomllib

import pytest

from conftest import ROOT, run_cli
from wmr_hil.bridges.fmu import FmuLink
from wmr_hil.bridges.fmu.probe import known_factor
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.exceptions import BadInputError
from wmr_hil.seam.fmubuild import cached_fmu

pytestmark = pytest.mark.fmu

D2R, RPM = math.pi / 180.0, 2.0 * math.pi / 60.0


@pytest.fixture(scope="module")
def plants():
    out = {}
    for name, folder, version, toml in (("acme", "fmu_thirdparty", "3.0", "thirdparty.toml"),
                                        ("zephyr", "fmu_zephyr", "2.0", "zephyr.toml")):
        d = ROOT / "tests" / folder
        doc = tomllib.loads((d / toml).read_text())
        doc["fmu"]["path"] = str(cached_fmu(d, version))
        out[name] = doc
    return out


def scaled(sec: str, key: str, scale: float):
    def edit(doc):
        e = doc[sec][key]
        doc[sec][key] = dict({"variable": e} if isinstance(e, str) else e, scale=scale)
    return edit


def swapped(sec: str, a: str, b: str):
    def edit(doc):
        doc[sec][a], doc[sec][b] = doc[sec][b], doc[sec][a]
    return edit


def param_scale(key: str, scale: float):
    def edit(doc):
        doc["parameters"][key]["scale"] = scale
    return edit


#: (plant, what is wrong, edits, initial heading [rad], field named, cause named)
CATALOGUE = [
    ("acme", "heading in degrees", [scaled("measurements", "theta_rad", 1.0)], 0.0,
     "measurements.theta_rad:", "degrees taken for radians"),
    ("acme", "heading in degrees, robot facing +y", [scaled("measurements", "theta_rad", 1.0)], math.pi / 2,
     "measurements.theta_rad:", "degrees taken for radians"),
    ("acme", "heading sign flipped", [scaled("measurements", "theta_rad", -D2R)], 0.0,
     "measurements.theta_rad:", "a flipped sign"),
    ("acme", "wheel speeds swapped", [swapped("measurements", "wheel_left_radps", "wheel_right_radps")], 0.0,
     "measurements.wheel_left_radps and wheel_right_radps", "swap wheel_left_radps and wheel_right_radps"),
    ("acme", "torque commands swapped", [swapped("commands", "tau_left_nm", "tau_right_nm")], 0.0,
     "commands.tau_left_nm / tau_right_nm:", "swapped wheels"),
    ("acme", "their convention ignored (commands and wheels as ours)",
     [swapped("commands", "tau_left_nm", "tau_right_nm"),
      swapped("measurements", "wheel_left_radps", "wheel_right_radps")], 0.0,
     "commands.tau_left_nm / tau_right_nm and the wheel speeds", "wheel convention is the usual one"),
    ("acme", "left motor mirrored", [scaled("commands", "tau_left_nm", -1000.0)], 0.0,
     "commands.tau_left_nm:", "mirrored motor"),
    ("acme", "right motor mirrored", [scaled("commands", "tau_right_nm", -1000.0)], 0.0,
     "commands.tau_right_nm:", "mirrored motor"),
    ("acme", "torques in N.m to an mN.m input", [scaled("commands", "tau_left_nm", 1.0),
                                                scaled("commands", "tau_right_nm", 1.0)], 0.0,
     "commands.tau_left_nm / tau_right_nm:", "N.m for mN.m"),
    ("acme", "x in mm", [scaled("measurements", "x_m", 1.0)], 0.0, "measurements.x_m:", "mm for m"),
    ("acme", "y in mm, robot facing +y", [scaled("measurements", "y_m", 1.0)], math.pi / 2,
     "measurements.y_m:", "mm for m"),
    ("acme", "wheel speeds in rpm", [scaled("measurements", "wheel_left_radps", 1.0),
                                     scaled("measurements", "wheel_right_radps", 1.0)], 0.0,
     "measurements.wheel_left_radps and wheel_right_radps", "rpm taken for rad/s"),
    ("acme", "the half-track given as the track", [param_scale("trackWidth_mm", 1000.0)], 0.0,
     "parameters.trackWidth_mm", "the track taken for the half-track"),
    ("zephyr", "yaw rate in deg/s", [scaled("measurements", "omega_radps", 1.0)], 0.0,
     "measurements.omega_radps:", "degrees taken for radians"),
    ("zephyr", "v in mm/s", [scaled("measurements", "v_mps", 1.0)], 0.0, "measurements.v_mps:", "mm/s for m/s"),
    ("zephyr", "wheel speeds swapped", [swapped("measurements", "wheel_left_radps", "wheel_right_radps")], 0.0,
     "measurements.wheel_left_radps and wheel_right_radps: swapped wheels", "fix: swap them"),
    ("zephyr", "mirrored right encoder not negated", [scaled("measurements", "wheel_right_radps", -RPM)], 0.0,
     "measurements.wheel_right_radps:", "a flipped sign"),
]


def _mapping(plants, plant, edits):
    doc = copy.deepcopy(plants[plant])
    for e in edits:
        e(doc)
    return doc


@pytest.mark.parametrize("plant,what,edits,theta0,field,cause", CATALOGUE, ids=[c[1] for c in CATALOGUE])
def test_a_wrong_mapping_is_refused_naming_field_and_cause(plants, plant, what, edits, theta0, field, cause):
    mp = _mapping(plants, plant, edits)
    with pytest.raises(BadInputError) as ei:  # exit 2
        with FmuLink(RobotParams(), InitialState(theta_rad=theta0), plant_config=mp) as link:
            link.start()
    msg = str(ei.value)
    assert field in msg and cause in msg, msg
    assert "open-loop probe at start" in msg and msg.count("\n") == 0  # one diagnosis, not a cascade


@pytest.mark.parametrize("plant", ["acme", "zephyr"])
def test_right_mappings_pass_and_start_where_they_were_told(plants, plant):
    ini = InitialState(x_m=1.0, y_m=-2.0, theta_rad=0.7)
    with FmuLink(RobotParams(), ini, plant_config=plants[plant]) as link:
        m = link.start()  # the probe ran, and the FMU was reset to the scenario's start
        assert (m.t_s, m.v_mps, m.omega_radps) == (0.0, 0.0, 0.0)
        assert m.x_m == pytest.approx(1.0, abs=1e-9) and m.theta_rad == pytest.approx(0.7, abs=1e-9)
        m1 = link.exchange(1.0, 1.0, 1e-3)
        assert m1.t_s == pytest.approx(1e-3) and m1.v_mps > 0.0


def test_the_probe_can_be_switched_off(plants):
    mp = _mapping(plants, "acme", [scaled("measurements", "theta_rad", 1.0)])
    mp["checks"] = {"motion_probe": False}
    with FmuLink(RobotParams(), InitialState(), plant_config=mp) as link:
        link.start()  # the user's call; the run is then theirs to judge


def test_known_factors():
    assert "degrees" in known_factor(180.0 / math.pi) and "rpm" in known_factor(60 / (2 * math.pi))
    assert "flipped sign and milli" in known_factor(-1000.0) and known_factor(1.3) is None


def test_run_and_validate_refuse_a_heading_in_degrees_with_exit_2(plants, tmp_path, monkeypatch):
    monkeypatch.setenv("WMR_HIL_ACME_FMU", plants["acme"]["fmu"]["path"])
    text = (ROOT / "tests" / "fmu_thirdparty" / "thirdparty.toml").read_text()
    right = 'theta_rad = { variable = "heading_deg", scale = 0.017453292519943295 }'
    assert right in text
    path = tmp_path / "acme_deg.toml"
    path.write_text(text.replace(right, 'theta_rad = { variable = "heading_deg", scale = 1.0 }'))
    code, out, err = run_cli("run", "case1", "--plant-config", str(path), "--duration", "1")
    assert code == 2 and "Traceback" not in err, err
    assert "measurements.theta_rad:" in err and "degrees taken for radians" in err and "scale = 0.0174533" in err
    code, out, verr = run_cli("validate", str(path))
    assert code == 2 and "measurements.theta_rad:" in verr and "degrees taken for radians" in verr
    good = tmp_path / "acme.toml"
    good.write_text(text)
    code, out, err = run_cli("validate", str(good))
    assert code == 0 and "motion probe (80 steps" in out, err


def test_validate_strict_turns_unit_warnings_into_errors(plants, tmp_path, monkeypatch):
    """A scale against the FMU's declared unit that the probe cannot see (the heading of a
    plant whose mapping has no probe): a warning, exit 0; with --strict an error, exit 2."""
    monkeypatch.setenv("WMR_HIL_ACME_FMU", plants["acme"]["fmu"]["path"])
    text = (ROOT / "tests" / "fmu_thirdparty" / "thirdparty.toml").read_text()
    right = 'theta_rad = { variable = "heading_deg", scale = 0.017453292519943295 }'
    path = tmp_path / "acme_deg.toml"
    path.write_text(text.replace(right, 'theta_rad = { variable = "heading_deg", scale = 1.0 }')
                    + "\n[checks]\nmotion_probe = false\n")
    code, out, err = run_cli("validate", str(path))
    assert code == 0 and "warning:" in err and "theta_rad" in err, err
    code, out, err = run_cli("validate", "--strict", str(path))
    assert code == 2 and "error:" in err and "theta_rad" in err and "wants scale = 0.01745329252" in err, err
