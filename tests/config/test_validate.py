"""``wmr-hil validate``: every kind of config file recognised by its content and checked as
a run would check it; plant mappings against their FMU's model description."""

from __future__ import annotations

import pytest

from conftest import CONFIGS, ROOT, run_cli
from wmr_hil.seam.fmubuild import cached_fmu

ZEPHYR = ROOT / "tests" / "fmu_zephyr"


@pytest.mark.fmu
@pytest.mark.parametrize("rel, kind", [
    ("scenarios/case2.toml", "scenario"),
    ("plants/wmr_plant_fmi2.toml", "plant mapping"),
    ("plants/wmr_plant_fmi3.toml", "plant mapping"),
    ("can/can.toml", "CAN link config"),
    ("can/wmr.dbc", "CAN database"),
    ("zenoh/session.json5", "zenoh session config"),
    ("zenoh/keys.toml", "zenoh key table"),
    ("robot.toml", "robot file"),
    ("controllers.toml", "controllers file"),
])
def test_shipped_configs_are_recognised_and_valid(rel, kind):
    code, out, err = run_cli("validate", str(CONFIGS / rel))
    assert code == 0, err
    assert f": ok ({kind}" in out


@pytest.mark.fmu
def test_every_shipped_config_file_validates():
    files = [p for p in CONFIGS.rglob("*") if p.suffix in (".toml", ".json5", ".dbc")]
    code, out, err = run_cli("validate", *map(str, files))
    assert code == 0, err
    assert out.count(": ok (") == len(files)


def test_a_file_of_no_known_kind_is_exit_2():
    code, _, err = run_cli("validate", str(ROOT / "pyproject.toml"))
    assert code == 2 and "not a file 'wmr-hil validate' knows" in err and "build-system" in err


@pytest.fixture
def zephyr(tmp_path):
    """The Zephyr mapping with its FMU path filled in, and a writer of variants of it."""
    text = (ZEPHYR / "zephyr.toml").read_text().replace("${WMR_HIL_ZEPHYR_FMU}",
                                                        str(cached_fmu(ZEPHYR, "2.0")))

    def variant(old: str = "", new: str = "") -> str:
        assert old in text
        p = tmp_path / "m.toml"
        p.write_text(text.replace(old, new))
        return str(p)
    return variant


@pytest.mark.fmu
def test_mapping_is_checked_against_the_fmu_without_running(zephyr):
    code, out, err = run_cli("validate", zephyr())
    assert code == 0, err
    assert "FMU 'Zephyr DD-2' (FMI 2.0, guid {5e1d2a40-7c1b-4f0e-9a55-2d2d2f0c0a02})" in out
    assert "commands.tau_left_nm -> 'drive.right.torque' (input, continuous, Real, mN.m, scale -1000)" in out
    assert 'parameters."chassis.mass" = robot.mass_kg (fixed, kg)' in out
    assert "delta_mass_kg (emulated when a scenario needs it)" in out
    assert "v_loss_frac (refused when a scenario needs it)" in out
    assert "warning" not in err


@pytest.mark.fmu
@pytest.mark.parametrize("old, new, frag", [
    # a name that is not there, with the near ones offered
    ('variable = "pos.x"', 'variable = "pos.X"',
     "measurements.x_m: FMU has no output 'pos.X' (did you mean 'pos.x'"),
    # causality: an output used as a command
    ('variable = "drive.left.torque"', 'variable = "odom.v"',
     "commands.tau_right_nm: FMU variable 'odom.v' is an output, not an input"),
    # variability: a constant output cannot be a measurement
    ('variable = "odom.v"', 'variable = "info.wheelCount"',
     "measurements.v_mps: FMU output 'info.wheelCount' has variability 'constant'"),
    # an input mapped twice
    ('variable = "drive.left.torque"', 'variable = "drive.right.torque"',
     "commands.tau_right_nm: FMU input 'drive.right.torque' is already mapped to commands.tau_left_nm"),
    # a dotted parameter name left unquoted: TOML makes it a table
    ('"chassis.mass" = "robot.mass_kg"', 'chassis.mass = "robot.mass_kg"',
     'parameters.chassis: a table, not a value; FMU parameter names with dots must be quoted '
     'keys in TOML: write "chassis.mass" = ...'),
    # an unquoted variable name is not TOML at all
    ('{ variable = "pos.y", scale = 0.001 }', 'pos.y',
     'a string value (an FMU variable name, a path) must be quoted'),
])
def test_mapping_errors_name_the_field_and_are_exit_2(zephyr, old, new, frag):
    code, out, err = run_cli("validate", zephyr(old, new))
    assert code == 2 and frag in err and "Traceback" not in err, err


@pytest.mark.fmu
def test_a_scale_that_disagrees_with_the_fmus_unit_is_a_warning(zephyr):
    code, out, err = run_cli("validate", zephyr('variable = "pos.x", scale = 0.001', 'variable = "pos.x"'))
    # the declared unit's advice is printed, and (issue 19) the motion probe then finds the
    # position moving 1000 x as fast as v says: refused, exit 2, naming the field
    assert code == 2 and "measurements.x_m: the position moves" in err and "mm for m" in err, err
    assert ("measurements.x_m: FMU variable 'pos.x' is in 'mm' "
            "(1 mm = 0.001 SI): ours = scale * fmu wants scale = 0.001") in err


@pytest.mark.fmu
def test_mapping_errors_are_exit_2_when_running_too(zephyr):
    code, _, err = run_cli("run", "case1", "--duration", "0.1", "--plant-config",
                           zephyr('variable = "pos.x"', 'variable = "pos.X"'))
    assert code == 2 and "did you mean 'pos.x'" in err
