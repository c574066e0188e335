"""Realising a scenario on the plant at hand: native, emulated at the interface, refused."""

from __future__ import annotations

import json
import math
import tomllib
from types import SimpleNamespace

import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.config.scenario import load_scenario
from wmr_hil.exceptions import BadInputError, UnsupportedChannelError
from wmr_hil.seam.faults import FaultLayer, FaultSpec
from wmr_hil.seam.fmubuild import cached_fmu
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlantLink
from wmr_hil.seam.realise import realise
from wmr_hil.run.runner import run_scenario

ROBOT = RobotParams()
DT = 1e-3
THIRD = SCENARIOS.parent.parent / "tests" / "fmu_thirdparty"


class BarePlant(ReferencePlantLink):
    """The reference plant without any plant-side input (a plant of another make)."""

    plant_channels = frozenset()


class Spy(BarePlant):
    """Keeps the torques that reach the plant."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.sent = []

    def exchange(self, tl, tr, dt):
        self.sent.append((tl, tr))
        return super().exchange(tl, tr, dt)


def test_mass_and_inertia_are_emulated_as_torque_scalings():
    dm, di = 3.0, -0.5
    layer = FaultLayer(Spy(ROBOT, InitialState()), [FaultSpec("delta_mass_kg", value=dm, where="model_error[0]"),
                                                    FaultSpec("delta_inertia_kgm2", value=di, where="model_error[1]")], DT)
    assert layer.realisation.emulated == ["delta_mass_kg", "delta_inertia_kgm2"]
    layer.start()
    layer.begin_tick(0.0)
    layer.exchange(4.0, 1.0, DT)
    (tl, tr), = layer.inner.sent
    m, i = ROBOT.mass_kg, ROBOT.inertia_kgm2
    assert tl + tr == pytest.approx(5.0 * m / (m + dm), rel=1e-15)
    assert tl - tr == pytest.approx(3.0 * i / (i + di), rel=1e-15)
    assert layer.applied_torques == (4.0, 1.0)  # the drives' torques are recorded as they are
    assert layer.injected == {"delta_mass_kg": dm, "delta_inertia_kgm2": di}


def _pose_trace(sc, plant_link_cls, controller="ftc"):
    """Run ``sc`` on a reference-plant link class (native channels or bare)."""
    from wmr_hil.seam.registry import LINKS

    rows = []

    class Trace:
        def tick(self, k, t, m, ctrl, ex, ey, eth):
            rows.append((m.x_m, m.y_m, m.theta_rad, m.v_mps, m.omega_radps))

        def close(self, result):
            pass

    old = LINKS.builtins["reference"]
    mod = __name__
    LINKS.builtins["reference"] = f"{mod}:{plant_link_cls.__name__}"
    try:
        res = run_scenario(sc, controller, "reference", telemetry=Trace())
    finally:
        LINKS.builtins["reference"] = old
    return res, rows


def test_emulation_is_exact_for_the_rigid_body_plant(case1):
    """case 1 (time-varying mass and inertia) on a plant without those inputs follows the
    plant that has them to rounding: the derivation in docs/faults.md is exact for eq. 9-10."""
    res_n, native = _pose_trace(case1, ReferencePlantLink)
    res_e, emulated = _pose_trace(case1, BarePlant)
    assert res_e.completed and len(native) == len(emulated) == 40000
    diff = max(abs(a - b) for ra, rb in zip(native, emulated) for a, b in zip(ra, rb))
    assert diff <= 1e-9
    assert res_n.realisation["delta_mass_kg"]["how"] == "native"
    r = res_e.realisation["delta_mass_kg"]
    assert r["how"] == "emulated" and r["exact"] is True and r["declared_in"] == ["model_error[0]"]
    assert "m/(m + dm)" in r["detail"] and "I/(I + dI)" in res_e.realisation["delta_inertia_kgm2"]["detail"]


def test_emulation_is_not_claimed_exact_where_it_is_not():
    specs = [FaultSpec("delta_mass_kg", value=1.0)]
    bare = BarePlant(ROBOT, InitialState())
    # friction (the sensing issue's realistic robot): an approximation, and it says so
    rough = SimpleNamespace(**{k: getattr(ROBOT, k) for k in RobotParams.__slots__}, frictionless=False)
    r = realise(specs, bare, rough).channels["delta_mass_kg"]
    assert r.exact is False and "friction" in r.note
    # a plant whose mass is not set from the robot file
    bare.robot_fields = lambda: frozenset()
    r = realise(specs, bare, ROBOT).channels["delta_mass_kg"]
    assert r.exact is False and "robot.mass_kg" in r.note
    # a plant of unknown dynamics: exact only if it is the rigid-body model
    bare.rigid_body = None
    bare.robot_fields = lambda: frozenset({"mass_kg"})
    r = realise(specs, bare, ROBOT).channels["delta_mass_kg"]
    assert r.exact is None and "approximation for other dynamics" in r.note


@pytest.mark.parametrize("group", ["faults", "model_error"])
def test_velocity_losses_are_refused_naming_fault_plant_and_fix(group):
    spec = FaultSpec("v_loss_frac", value=0.2, where=f"{group}[3]")
    with pytest.raises(UnsupportedChannelError) as ei:
        FaultLayer(BarePlant(ROBOT, InitialState()), [spec], DT, scenario="demo")
    msg = str(ei.value)
    assert isinstance(ei.value, BadInputError)  # exit 2
    assert "scenario demo cannot run" in msg and f"{group}[3]: v_loss_frac" in msg
    assert "plant 'reference'" in msg and "cannot be emulated at the interface" in msg
    assert "run it on a plant that offers v_loss_frac" in msg
    if group == "faults":
        assert "a fault in [[faults]]" in msg and "model_error" not in msg
    else:
        assert "model error in [[model_error]]" in msg and "[[faults]]" not in msg


def test_an_impossible_emulated_mass_stops_with_a_clear_error():
    layer = FaultLayer(BarePlant(ROBOT, InitialState()), [FaultSpec("delta_mass_kg", value=-20.0)], DT)
    layer.start()
    with pytest.raises(BadInputError, match=r"delta_mass_kg: m \+ dm = -5.0 kg"):
        layer.begin_tick(0.0)


@pytest.fixture
def acme_bare(tmp_path):
    """The third-party test FMU mapped without its payload inputs."""
    text = (THIRD / "thirdparty.toml").read_text()
    text = text[:text.index("[plant_channels]")] + text[text.index("[parameters]"):]
    path = tmp_path / "acme_bare.toml"
    path.write_text(text.replace("${WMR_HIL_ACME_FMU}", str(cached_fmu(THIRD, "3.0"))))
    assert "plant_channels" not in tomllib.loads(path.read_text())
    return path


@pytest.mark.fmu
def test_cli_prints_and_stores_the_realisation_and_the_fmu(acme_bare, tmp_path):
    code, out, err = run_cli("compare", "case1", "--plant-config", str(acme_bare), "--controllers-list",
                             "ftc", "--json", str(tmp_path / "c.json"), "--record", str(tmp_path / "rec"))
    assert code == 0, err
    assert "FMU: ACME DiffDrive 3000 (FMI 3.0, instantiationToken {acme-diffdrive-3000-0001})" in out
    assert "delta_mass_kg (model_error[0]): emulated at the interface" in out
    doc = json.loads((tmp_path / "c.json").read_text())
    assert doc["plant_info"]["fmu"]["model_name"] == "ACME DiffDrive 3000"
    assert doc["plant_info"]["fmu"]["instantiation_token"] == "{acme-diffdrive-3000-0001}"
    assert doc["realisation"]["delta_inertia_kgm2"]["how"] == "emulated"
    assert doc["realisation"]["delta_inertia_kgm2"]["exact"] is None  # a plant of another make
    meta = json.loads((tmp_path / "rec" / "case1_ftc_fmu.meta.json").read_text())
    assert meta["realisation"] == doc["realisation"]
    assert meta["plant"]["fmu"]["fmi_version"] == "3.0" and meta["plant"]["link"] == "fmu"
    assert not math.isnan(doc["controllers"]["ftc"]["rmse_position_m"])


@pytest.mark.fmu
def test_own_fmu_is_named_with_its_guid(tmp_path):
    code, out, err = run_cli("run", "case1", "--duration", "0.5", "--json", str(tmp_path / "r.json"))
    assert code == 0, err
    doc = json.loads((tmp_path / "r.json").read_text())
    fmu = doc["plant_info"]["fmu"]
    assert fmu["fmi_version"] == "2.0" and fmu["guid"] and fmu["path"].endswith(".fmu")
    assert f"guid {fmu['guid']}" in out
    assert doc["realisation"]["delta_mass_kg"]["detail"] == "native: FMU input 'delta_mass_kg'"


@pytest.mark.fmu
def test_scenario_name_and_exit_2_when_refused_on_the_command_line(acme_bare):
    sc = load_scenario(SCENARIOS / "case2.toml")
    assert {f.channel for f in sc.faults} >= {"v_loss_frac", "omega_loss_frac"}
    code, out, err = run_cli("run", "case2", "--plant-config", str(acme_bare))
    assert code == 2 and "scenario case2 cannot run" in err and "Traceback" not in err
