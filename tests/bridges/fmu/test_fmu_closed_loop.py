"""The case studies closed over the FMU link: the same trajectories as on the reference
plant (FMI 2.0 and 3.0, all three controllers), and on a third-party plant through its
mapping file alone."""

import os

import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.exceptions import UnsupportedChannelError
from wmr_hil.seam.fmubuild import cached_fmu
from wmr_hil.run.runner import run_scenario

THIRD = SCENARIOS.parent.parent / "tests" / "fmu_thirdparty"
#: same integrator, same step, same arithmetic order: the pose agrees to rounding
TOL_OWN = 1e-9
#: the third-party plant's arithmetic differs in order and goes through mm, deg and rpm
TOL_THIRD = 1e-6
#: the equality runs' horizon in the default tier: case 2's faults start at 8 s, so 12 s
#: holds the transient, the evaluation start (5 s), the fault and the reaction to it; the
#: scenarios' whole 40 s run in the slow tier (None: the scenario's own duration)
HORIZON_S = 12.0
HORIZONS = [pytest.param(HORIZON_S, id="12s"), pytest.param(None, id="40s", marks=pytest.mark.slow)]


class PoseTrace:
    """Telemetry hook that keeps the pose of every tick."""

    def __init__(self):
        self.rows = []

    def tick(self, k, t, m, ctrl, ex, ey, eth):
        self.rows.append((t, m.x_m, m.y_m, m.theta_rad, m.v_mps, m.omega_radps))

    def close(self, result):
        self.result = result


def _trace(sc, controller, plant, duration_s=None, **opts):
    tr = PoseTrace()
    res = run_scenario(sc, controller, plant, opts or None, duration_s=duration_s, telemetry=tr)
    return res, tr.rows


def _max_diff(a, b):
    assert len(a) == len(b)
    return max(max(abs(p - q) for p, q in zip(ra[1:], rb[1:])) for ra, rb in zip(a, b))


@pytest.fixture(scope="module")
def reference_traces(case1, case2):
    """(case, controller, horizon) -> the reference plant's run and pose trace, once per module."""
    cases = {c.name: c for c in (case1, case2)}
    cache = {}

    def get(case, controller, duration_s=HORIZON_S):
        if (case, controller, duration_s) not in cache:
            cache[case, controller, duration_s] = _trace(cases[case], controller, "reference", duration_s)
        return cache[case, controller, duration_s]
    return get


@pytest.mark.fmu
@pytest.mark.parametrize("duration_s", HORIZONS)
@pytest.mark.parametrize("plant_config", ["wmr_plant_fmi2", "wmr_plant_fmi3"])
@pytest.mark.parametrize("controller", ["pid", "ipid", "ftc"])
@pytest.mark.parametrize("case", ["case1", "case2"])
def test_case_on_own_fmu_equals_reference(request, reference_traces, case, controller, plant_config,
                                          duration_s):
    sc = request.getfixturevalue(case)
    res, rows = _trace(sc, controller, "fmu", duration_s, plant_config=plant_config)
    ref_res, ref_rows = reference_traces(case, controller, duration_s)
    assert res.completed and len(rows) == round((duration_s or sc.duration_s) / sc.dt_s)
    assert _max_diff(rows, ref_rows) <= TOL_OWN
    for k, v in ref_res.metrics.items():
        if v is None:  # e.g. no "after fault" in case 1
            assert res.metrics[k] is None
        else:
            assert res.metrics[k] == pytest.approx(v, rel=1e-6, abs=1e-12), k


@pytest.fixture
def acme(monkeypatch):
    monkeypatch.setenv("WMR_HIL_ACME_FMU", str(cached_fmu(THIRD, "3.0")))
    return str(THIRD / "thirdparty.toml")


@pytest.mark.fmu
@pytest.mark.parametrize("duration_s", HORIZONS)
@pytest.mark.parametrize("controller", ["pid", "ftc"])
def test_case1_on_third_party_fmu_through_its_mapping(case1, reference_traces, acme, controller, duration_s):
    res, rows = _trace(case1, controller, "fmu", duration_s, plant_config=acme)
    assert res.completed
    assert _max_diff(rows, reference_traces("case1", controller, duration_s)[1]) <= TOL_THIRD


@pytest.mark.fmu
def test_case2_on_a_plant_without_fault_inputs_is_refused(case2, acme):
    with pytest.raises(UnsupportedChannelError) as ei:
        run_scenario(case2, "ftc", "fmu", {"plant_config": acme})
    msg = str(ei.value)
    for frag in ("scenario case2 cannot run", "faults[0]: v_loss_frac", "faults[1]: omega_loss_frac",
                 "a fault in [[faults]]", "ACME DiffDrive 3000", "cannot be emulated at the interface",
                 "under [plant_channels] in " + acme):
        assert frag in msg, frag
    assert "model_error" not in msg  # the mass and inertia are realised (natively here)
    code, out, err = run_cli("compare", str(SCENARIOS / "case2.toml"), "--plant", "fmu",
                             "--plant-config", acme)
    assert code == 2 and "v_loss_frac" in err and "Traceback" not in err


@pytest.mark.fmu
def test_compare_on_fmu_from_the_cli(tmp_path):
    import json
    code, out, err = run_cli("compare", str(SCENARIOS / "case2.toml"), "--plant", "fmu",
                             "--json", str(tmp_path / "c.json"))
    assert code == 0, err
    doc = json.loads((tmp_path / "c.json").read_text())
    assert doc["plant"] == "fmu"
    c = doc["controllers"]
    assert c["ftc"]["rmse_position_after_fault_m"] <= 0.5 * c["pid"]["rmse_position_after_fault_m"]


@pytest.mark.fmu
@pytest.mark.parametrize("duration_s", HORIZONS)
@pytest.mark.parametrize("plant_config", ["wmr_plant_fmi2", "wmr_plant_fmi3"])
def test_realistic_robot_friction_and_lag_on_own_fmu_equals_reference(plant_config, duration_s):
    """configs/robot_realistic.toml (viscous + Coulomb friction, motor lag): the C plant
    repeats the Python arithmetic in the same order, so the two agree to rounding."""
    from conftest import CONFIGS
    from wmr_hil.config.scenario import load_scenario
    sc = load_scenario(SCENARIOS / "case2.toml", robot_path=CONFIGS / "robot_realistic.toml")
    assert not sc.robot.frictionless
    for controller in ("pid", "ftc"):
        ref, ref_rows = _trace(sc, controller, "reference", duration_s)
        res, rows = _trace(sc, controller, "fmu", duration_s, plant_config=plant_config)
        assert res.completed and len(rows) == round((duration_s or sc.duration_s) / sc.dt_s)
        assert _max_diff(rows, ref_rows) <= TOL_OWN
        # and friction changed the run: not the frictionless trajectory
        assert ref.metrics["rmse_position_after_fault_m"] != pytest.approx(
            run_scenario(load_scenario(SCENARIOS / "case2.toml"), controller, "reference",
                         duration_s=duration_s).metrics["rmse_position_after_fault_m"], rel=1e-3)
