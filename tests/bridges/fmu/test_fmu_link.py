"""The ``fmu`` link: open-loop equivalence with the reference plant, mappings, errors."""

from __future__ import annotations

import math
import re
import tomllib
import zipfile
from pathlib import Path

import pytest

from wmr_hil.bridges.fmu import FmuLink, FmuMappingError, load_mapping
from wmr_hil.exceptions import (
    ConfigError,
    LinkConfigError,
    LinkInitializationError,
    LinkOperationError,
    PlantError,
    UnsupportedChannelError,
)
from wmr_hil.seam.fmubuild import cached_fmu, ensure_fmu
from wmr_hil.seam.link import make_link
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlantLink
from wmr_hil.control.signals import PLANT_CHANNELS

REPO = Path(__file__).resolve().parents[3]
PLANTS = REPO / "configs" / "plants"
THIRD = Path(__file__).resolve().parents[2] / "fmu_thirdparty"
OWN_TOL = 1e-9
#: the third-party plant goes through mN.m, mm, deg and rpm and back and integrates in a
#: different (vector) order; 2000 steps agree to ~1e-14, the bound leaves room for libm
THIRD_TOL = 1e-9

ROBOT = RobotParams()
INITIAL = InitialState(x_m=0.4, y_m=-0.2, theta_rad=0.3, v_mps=0.1, omega_radps=-0.05)
INITIAL_POSE_ONLY = InitialState(x_m=0.4, y_m=-0.2, theta_rad=0.3)  # ACME starts at rest


@pytest.fixture(scope="session")
def acme_fmu() -> Path:
    return cached_fmu(THIRD, "3.0")


@pytest.fixture
def acme(monkeypatch, acme_fmu) -> Path:
    """The third-party mapping file, with its FMU path variable pointing at the build."""
    monkeypatch.setenv("WMR_HIL_ACME_FMU", str(acme_fmu))
    return THIRD / "thirdparty.toml"


def _acme_dict(**params) -> dict:
    data = tomllib.loads((THIRD / "thirdparty.toml").read_text())
    data["parameters"].update(params)
    return data


def _own_dict(version: str = "2.0") -> dict:
    return tomllib.loads((PLANTS / f"wmr_plant_fmi{version[0]}.toml").read_text())


def _write(tmp_path: Path, data: dict | str, name: str = "plant.toml") -> Path:
    if isinstance(data, dict):
        lines = []
        for sec, body in data.items():
            lines.append(f"[{sec}]")
            for k, v in body.items():
                lines.append(f"{k} = {_toml(v)}")
        data = "\n".join(lines) + "\n"
    p = tmp_path / name
    p.write_text(data)
    return p


def _toml(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    if isinstance(v, str):
        return '"' + v + '"'
    return repr(v)


def _torques(k: int) -> tuple[float, float]:
    t = k * 1e-3
    return 3.0 * math.sin(2.0 * t) + 1.0, 2.0 * math.cos(3.0 * t) - 0.5 * (t > 1.2)


def _run_pair(link, ref, n=2000, channels=True, dt=1e-3):
    """Drive both links with the same torques and channel schedule; max |difference| per field."""
    worst = [0.0] * 8
    a, b = link.start(), ref.start()
    worst = [max(w, abs(p - q)) for w, p, q in zip(worst, a, b)]
    schedule = {300: ("v_loss_frac", 0.25), 600: ("omega_loss_frac", 0.3), 900: ("delta_mass_kg", 3.0),
                1100: ("delta_inertia_kgm2", -0.5), 1500: ("v_loss_frac", 0.0)}
    for k in range(n):
        if channels and k in schedule and (channels is True or schedule[k][0] in channels):
            ch, v = schedule[k]
            link.set_plant_input(ch, v)
            ref.set_plant_input(ch, v)
        tl, tr = _torques(k)
        a, b = link.exchange(tl, tr, dt), ref.exchange(tl, tr, dt)
        worst = [max(w, abs(p - q)) for w, p, q in zip(worst, a, b)]
    return worst, a, b


@pytest.mark.fmu
@pytest.mark.parametrize("config", [None, "wmr_plant_fmi3", str(PLANTS / "wmr_plant_fmi2.toml")])
def test_own_fmu_matches_reference_plant(config):
    with FmuLink(ROBOT, INITIAL, config) as link:
        worst, a, b = _run_pair(link, ReferencePlantLink(ROBOT, INITIAL))
    assert max(worst) <= OWN_TOL, dict(zip(a._fields, worst))
    assert a.t_s == b.t_s
    assert abs(a.theta_rad - INITIAL.theta_rad) > 0.5 and a.x_m > 1.0  # it did turn and move
    assert link.plant_channels == frozenset(PLANT_CHANNELS)


@pytest.mark.fmu
def test_third_party_fmu_matches_reference_plant_through_its_mapping(acme):
    with FmuLink(ROBOT, INITIAL_POSE_ONLY, acme) as link:
        payload = {"delta_mass_kg", "delta_inertia_kgm2"}  # a payload, but no fault inputs
        assert link.fmi_version == "3.0" and link.plant_channels == frozenset(payload)
        worst, a, b = _run_pair(link, ReferencePlantLink(ROBOT, INITIAL_POSE_ONLY), channels=payload)
    assert max(worst) <= THIRD_TOL, dict(zip(a._fields, worst))
    assert abs(a.omega_radps) > 1.0  # the swap of wheels mattered: a sign error would be visible


@pytest.mark.fmu
def test_other_robot_params_and_rk4_step_reach_the_fmu(acme):
    robot = RobotParams(mass_kg=20.0, inertia_kgm2=3.0, wheel_radius_m=0.15, half_track_m=0.4)
    for cfg in (None, acme):
        with FmuLink(robot, INITIAL_POSE_ONLY, cfg, rk4_step_s=4e-4) as link:
            worst, a, _ = _run_pair(link, ReferencePlantLink(robot, INITIAL_POSE_ONLY, rk4_step_s=4e-4),
                                    n=500, channels=False)
        assert max(worst) <= THIRD_TOL, (cfg, dict(zip(a._fields, worst)))


@pytest.mark.fmu
def test_wheel_speeds_or_body_velocities_are_derived_when_not_mapped():
    for drop in (("v_mps", "omega_radps"), ("wheel_left_radps", "wheel_right_radps")):
        data = _own_dict()
        for k in drop:
            del data["measurements"][k]
        with FmuLink(ROBOT, INITIAL, data) as link:
            worst, a, _ = _run_pair(link, ReferencePlantLink(ROBOT, INITIAL), n=800)
        assert max(worst) <= 1e-12, (drop, dict(zip(a._fields, worst)))


@pytest.mark.fmu
def test_communication_step_splits_exchange_into_do_steps():
    data = _own_dict()
    data["fmu"]["communication_step_s"] = 0.0005
    with FmuLink(ROBOT, INITIAL, data) as link:
        ref = ReferencePlantLink(ROBOT, INITIAL)
        link.start()
        ref.start()
        for k in range(200):
            tl, tr = _torques(k)
            a = link.exchange(tl, tr, 1e-3)
            ref.exchange(tl, tr, 5e-4)
            b = ref.exchange(tl, tr, 5e-4)  # two doSteps of 0.5 ms == two reference steps
            assert max(abs(p - q) for p, q in zip(a[1:], b[1:])) <= 1e-12
        with pytest.raises(LinkOperationError, match=r"dt_s = 0\.0012 is not a whole multiple of "
                                                     r"fmu\.communication_step_s = 0\.0005"):
            link.exchange(0.0, 0.0, 0.0012)


def test_an_unknown_option_is_refused_by_name():
    with pytest.raises(LinkConfigError, match=r"plant 'fmu': unknown option\(s\) ignored_option; "
                                              r"link 'fmu' .*takes: .*plant_config"):
        make_link("fmu", robot=ROBOT, initial=INITIAL, plant_config=None, ignored_option=1)


@pytest.mark.fmu
def test_start_twice_resets_and_registry_builds_the_link():
    link = make_link("fmu", robot=ROBOT, initial=INITIAL, plant_config=None, dt_s=1e-3)
    assert isinstance(link, FmuLink) and link.name == "fmu" and link.time_mode == "lockstep"
    m0 = link.start()
    for _ in range(100):
        link.exchange(5.0, 1.0, 1e-3)
    m1 = link.start()
    assert m1 == m0 and m0.t_s == 0.0
    link.shutdown()
    link.shutdown()  # idempotent
    with pytest.raises(LinkOperationError, match="start"):
        link.exchange(0.0, 0.0, 1e-3)


@pytest.mark.fmu
def test_shutdown_without_start_frees_everything():
    link = FmuLink(ROBOT, INITIAL)
    unzipdir = Path(link._unzipdir)
    assert unzipdir.is_dir()
    link.shutdown()
    assert not unzipdir.exists()


# ---- bad input: each message names the field, the value and what is valid ------------------


def test_missing_fmu_file(tmp_path):
    data = _own_dict()
    data["fmu"] = {"path": "nowhere/plant.fmu"}
    cfg = _write(tmp_path, data)
    with pytest.raises(LinkInitializationError, match=r"fmu\.path: FMU file '.*nowhere/plant\.fmu' not found"):
        FmuLink(ROBOT, INITIAL, cfg)


def test_mapping_file_missing():
    with pytest.raises(LinkInitializationError, match=r"plant_config: mapping file 'no/such\.toml' not found"):
        FmuLink(ROBOT, INITIAL, "no/such.toml")


@pytest.mark.fmu
def test_corrupt_fmu_files(tmp_path):
    data = _own_dict()
    (tmp_path / "garbage.fmu").write_bytes(b"\x00not a zip at all" * 10)
    data["fmu"] = {"path": "garbage.fmu"}
    with pytest.raises(LinkInitializationError, match=r"'.*garbage\.fmu' is not an FMU \(not a ZIP archive\)"):
        FmuLink(ROBOT, INITIAL, _write(tmp_path, data))
    with zipfile.ZipFile(tmp_path / "empty.fmu", "w") as zf:
        zf.writestr("hello.txt", "no model description here")
    data["fmu"] = {"path": "empty.fmu"}
    with pytest.raises(LinkInitializationError, match=r"'.*empty\.fmu' is corrupt: cannot read modelDescription\.xml"):
        FmuLink(ROBOT, INITIAL, _write(tmp_path, data))


def _rezip(src: Path, dst: Path, drop=lambda n: False, edit=None) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for n in zin.namelist():
            if drop(n):
                continue
            body = zin.read(n)
            if edit and n == "modelDescription.xml":
                body = edit(body.decode()).encode()
            zout.writestr(n, body)
    return dst


@pytest.mark.fmu
def test_fmu_without_binary_for_this_platform(tmp_path):
    _rezip(ensure_fmu("2.0"), tmp_path / "nobin.fmu", drop=lambda n: n.startswith("binaries/"))
    data = _own_dict()
    data["fmu"]["path"] = "nobin.fmu"
    with pytest.raises(LinkInitializationError) as ei:
        FmuLink(ROBOT, INITIAL, _write(tmp_path, data))
    msg = str(ei.value)
    assert "has no binary for this platform (binaries/linux64/wmr_plant.so)" in msg
    assert "it has binaries for: none" in msg and "sources" in msg


@pytest.mark.fmu
def test_model_exchange_only_fmu(tmp_path):
    def to_me(xml: str) -> str:
        xml = re.sub(r"<CoSimulation modelIdentifier=\"wmr_plant\"[^>]*>", '<ModelExchange modelIdentifier="wmr_plant">', xml)
        return xml.replace("</CoSimulation>", "</ModelExchange>")

    _rezip(ensure_fmu("2.0"), tmp_path / "me.fmu", edit=to_me)
    data = _own_dict()
    data["fmu"]["path"] = "me.fmu"
    with pytest.raises(LinkInitializationError, match=r"is a Model Exchange FMU only; FmuLink needs a Co-Simulation FMU"):
        FmuLink(ROBOT, INITIAL, _write(tmp_path, data))


@pytest.mark.fmu
def test_fmi_version_in_mapping_is_checked(tmp_path):
    data = _own_dict()
    data["fmu"] = {"path": str(ensure_fmu("2.0")), "fmi_version": "3.0"}
    with pytest.raises(LinkInitializationError, match=r"fmu\.fmi_version: mapping says '3\.0' but .* is FMI 2\.0"):
        FmuLink(ROBOT, INITIAL, data)


@pytest.mark.fmu
def test_unknown_variable_lists_the_ones_that_exist(acme):
    data = _acme_dict()
    data["measurements"]["wheel_left_radps"] = {"variable": "v_left"}
    with pytest.raises(FmuMappingError) as ei:
        FmuLink(ROBOT, INITIAL_POSE_ONLY, data)
    assert ("measurements.wheel_left_radps: FMU has no output 'v_left'; outputs are: "
            "posX_mm, posY_mm, heading_deg, wheelSpeed_L_rpm, wheelSpeed_R_rpm") in str(ei.value)
    assert isinstance(ei.value, ConfigError) and isinstance(ei.value, LinkInitializationError)


@pytest.mark.fmu
def test_wrong_causality_and_unknown_parameter_reported_together():
    data = _own_dict()
    data["commands"]["tau_left_nm"] = "x_m"
    data["measurements"]["y_m"] = "tau_right_Nm"
    data["parameters"]["mass"] = 15.0
    with pytest.raises(FmuMappingError) as ei:
        FmuLink(ROBOT, INITIAL, data)
    msg = str(ei.value)
    assert "3 problems" in msg
    assert ("commands.tau_left_nm: FMU variable 'x_m' is an output, not an input; inputs are: tau_left_Nm, "
            "tau_right_Nm, delta_mass_kg, delta_inertia_kgm2, v_loss_frac, omega_loss_frac") in msg
    assert "measurements.y_m: FMU variable 'tau_right_Nm' is an input, not an output; outputs are: x_m" in msg
    assert ("parameters.mass: FMU has no parameter 'mass' (did you mean 'mass_kg'?); parameters are: "
            "mass_kg, inertia_kgm2") in msg


def test_unknown_mapping_keys_all_reported(tmp_path):
    cfg = _write(tmp_path, """
[fmu]
path = "builtin:wmr_plant"
pat = "typo"
communication_step_s = -1
[commands]
tau_left_nm = { variable = "tau_left_Nm", scal = 2.0 }
tau_lef_nm = "tau_left_Nm"
[measurements]
x_m = "x_m"
y_m = "y_m"
theta_rad = "theta_rad"
[plant_channels]
v_loss = "v_loss_frac"
[parameters]
mass_kg = "robot.mass"
[bogus]
""")
    with pytest.raises(FmuMappingError) as ei:
        load_mapping(cfg)
    msg = str(ei.value)
    assert msg.startswith(str(cfg))
    for needle in (
        "bogus: unknown section; expected: fmu, commands, measurements, plant_channels, parameters",
        "fmu.pat: unknown key; expected one of: path, fmi_version, communication_step_s, instance_name",
        "fmu.communication_step_s: must be a number > 0, got -1",
        "commands.tau_lef_nm: unknown key; expected one of: tau_left_nm, tau_right_nm",
        "commands.tau_left_nm.scal: unknown key; expected variable, scale, offset",
        "commands.tau_right_nm: required",
        "plant_channels.v_loss: unknown key; expected one of: delta_mass_kg, delta_inertia_kgm2, "
        "v_loss_frac, omega_loss_frac",
        "parameters.mass_kg: unknown reference 'robot.mass'; expected a number or one of: robot.mass_kg",
        "measurements: map v_mps and omega_radps, or wheel_left_radps and wheel_right_radps",
    ):
        assert needle in msg, needle


def test_unknown_builtin_and_bad_version(tmp_path):
    cfg = _write(tmp_path, '[fmu]\npath = "builtin:other"\nfmi_version = "2"\n')
    with pytest.raises(FmuMappingError) as ei:
        load_mapping(cfg)
    assert "fmu.path: unknown built-in FMU 'builtin:other'; built-in: builtin:wmr_plant" in str(ei.value)
    assert "fmu.fmi_version: must be \"2.0\" or \"3.0\", got '2'" in str(ei.value)


def test_unset_path_variable(monkeypatch):
    monkeypatch.delenv("WMR_HIL_ACME_FMU", raising=False)
    with pytest.raises(LinkInitializationError, match=r"fmu\.path: '\$\{WMR_HIL_ACME_FMU\}' names an environment variable that is not set"):
        FmuLink(ROBOT, INITIAL_POSE_ONLY, THIRD / "thirdparty.toml")


@pytest.mark.fmu
def test_unmapped_plant_channel_raises_unsupported(acme):
    with FmuLink(ROBOT, INITIAL_POSE_ONLY, acme) as link:
        link.start()
        with pytest.raises(UnsupportedChannelError, match=r"plant 'fmu' has no plant-side channel 'v_loss_frac'; it offers: delta_inertia_kgm2, delta_mass_kg"):
            link.set_plant_input("v_loss_frac", 0.2)


@pytest.mark.fmu
def test_initial_state_the_mapping_cannot_set_is_refused(acme):
    with FmuLink(ROBOT, InitialState(v_mps=0.5), acme) as link:  # ACME has no initial speed
        with pytest.raises(LinkInitializationError, match=r"initial\.v_mps = 0\.5 but FMU 'acme_drive_fmi3\.fmu' starts at v_mps = 0\.0"):
            link.start()


@pytest.mark.fmu
def test_bad_parameter_value_is_refused_by_the_fmu():
    with FmuLink(RobotParams(mass_kg=-1.0), INITIAL) as link:
        with pytest.raises(LinkInitializationError) as ei:
            link.start()
    msg = str(ei.value)
    assert "fmi2SetReal (parameters.mass_kg: mass_kg = -1.0) failed with status 3 (error)" in msg
    assert "mass_kg: must be > 0, got -1" in msg  # the FMU's own log message


# ---- mid-run failures ------------------------------------------------------------------------


@pytest.mark.fmu
def test_failing_do_step_raises_plant_error_with_time_and_status(acme):
    link = FmuLink(ROBOT, INITIAL_POSE_ONLY, _acme_dict(fail_at_s=0.25))
    link.start()
    with pytest.raises(PlantError) as ei:
        for _ in range(1000):
            link.exchange(1.0, 1.0, 1e-3)
    err = ei.value
    assert err.t_s == pytest.approx(0.25, abs=1e-9)
    assert "fmi3DoStep failed with status 3 (error)" in str(err)
    assert "drive fault: controller board stopped" in str(err)
    assert type(err.__cause__).__name__ == "FMICallException" and err.__cause__.status == 3
    with pytest.raises(LinkOperationError, match="after a failure"):
        link.exchange(0.0, 0.0, 1e-3)
    link.shutdown()
    link.shutdown()
    assert link._slave is None and link._unzipdir is None


@pytest.mark.fmu
def test_non_finite_output_raises_plant_error_naming_the_output(acme):
    with FmuLink(ROBOT, INITIAL_POSE_ONLY, _acme_dict(nan_at_s=0.1)) as link:
        link.start()
        with pytest.raises(PlantError) as ei:
            for _ in range(1000):
                link.exchange(1.0, 0.5, 1e-3)
    assert ei.value.t_s == pytest.approx(0.1, abs=1e-9)
    assert "x_m = nan (from FMU output 'posX_mm')" in str(ei.value)
    assert "omega_radps = nan (derived)" in str(ei.value)


@pytest.mark.fmu
def test_own_fmu_reports_a_non_finite_state():
    with FmuLink(ROBOT, INITIAL) as link:
        link.start()
        link.exchange(1.0, 1.0, 1e-3)
        with pytest.raises(PlantError) as ei:
            link.exchange(1e308, 1e308, 1e-3)
    msg = str(ei.value)
    assert ei.value.t_s == pytest.approx(1e-3)
    assert "fmi2DoStep failed with status 3 (error)" in msg and "state became non-finite" in msg


@pytest.mark.fmu
def test_non_finite_torque_is_refused():
    with FmuLink(ROBOT, INITIAL, "wmr_plant_fmi3") as link:
        link.start()
        with pytest.raises(PlantError) as ei:
            link.exchange(float("nan"), 0.0, 1e-3)
    msg = str(ei.value)
    assert "fmi3SetFloat64 (tau_left_nm = nan, tau_right_nm = 0.0) failed with status 3 (error)" in msg
    assert "tau_left_Nm: must be finite" in msg
