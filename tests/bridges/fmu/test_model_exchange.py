"""Model Exchange behind the same link (bridges/fmu/me.py): the project's own plant FMU
(FMI 2.0 offers both interfaces) integrated between ticks by fmpy's CVode, fmpy's forward
Euler, or RK4, against its co-simulation interface (the C core's RK4)."""

from __future__ import annotations

import math
import tomllib

import pytest

from conftest import run_cli
from wmr_hil.bridges.fmu import FmuLink
from wmr_hil.bridges.fmu.mapping import DEFAULT_PLANT_CONFIG
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.exceptions import BadInputError

pytestmark = pytest.mark.fmu

N, DT = 500, 1e-3
MAPPING = tomllib.loads(DEFAULT_PLANT_CONFIG.read_text())


def mapping(**fmu):
    return dict(MAPPING, fmu=dict(MAPPING["fmu"], **fmu))


def trace(mp, n=N):
    with FmuLink(RobotParams(), InitialState(x_m=1.0, y_m=-0.5, theta_rad=0.3), plant_config=mp) as link:
        link.start()
        kind = type(link).__name__
        link.set_plant_input("delta_mass_kg", 2.0)
        link.set_plant_input("omega_loss_frac", 0.1)
        rows = [link.exchange(1.0 + 0.5 * (k % 7) / 7, 0.5 - 0.3 * math.sin(0.01 * k), DT) for k in range(n)]
    return kind, rows


@pytest.fixture(scope="module")
def cosim():
    kind, rows = trace(mapping())
    assert kind == "FmuLink"
    return rows


def worst(a, b):
    """Largest difference of each field over the run, relative to that field's largest value."""
    scale = [max(abs(r[i]) for r in a) or 1.0 for i in range(1, 8)]
    return max(abs(x[i] - y[i]) / scale[i - 1] for x, y in zip(a, b) for i in range(1, 8))


def test_rk4_between_ticks_equals_the_cosimulation_plant(cosim):
    kind, rows = trace(mapping(interface="model-exchange", solver="rk4"))
    assert kind == "FmuMeLink" and [r.t_s for r in rows] == [r.t_s for r in cosim]
    assert worst(cosim, rows) <= 1e-12  # the same RK4 on the same derivatives, to rounding


@pytest.mark.parametrize("rtol", [1e-8, 1e-10])
def test_cvode_is_within_its_tolerance(cosim, rtol):
    """CVode restarts at every tick (the held inputs jump); its error per tick is of the
    order of its tolerance: the bound is 20 x ticks x relative_tolerance (measured: 2.5e-5
    and 4.0e-7 at 1e-8 and 1e-10 over 500 ticks, i.e. 5 and 8 x ticks x rtol)."""
    _, rows = trace(mapping(interface="model-exchange", solver="cvode", relative_tolerance=rtol))
    err = worst(cosim, rows)
    assert err <= 20 * N * rtol, err
    assert err > 0.0  # another integrator: not bit-identical


def test_euler_converges_with_order_one(cosim):
    errs = [worst(cosim, trace(mapping(interface="model-exchange", solver="euler", solver_step_s=h))[1])
            for h in (1e-3, 5e-4)]
    assert 1.8 <= errs[0] / errs[1] <= 2.2, errs
    assert errs[0] <= 2.0 * 1e-3 * N * DT  # first order: O(h) times the run's length


def test_the_probe_and_refusals_hold_on_model_exchange():
    bad = mapping(interface="model-exchange", solver="rk4")
    bad["measurements"] = dict(bad["measurements"], theta_rad={"variable": "theta_rad", "scale": 57.29577951308232})
    with pytest.raises(BadInputError, match=r"measurements.theta_rad: .* looks like degrees taken for radians"):
        FmuLink(plant_config=bad)
    with pytest.raises(BadInputError, match=r"fmu.solver: must be one of 'cvode', 'euler', 'rk4', got 'lsoda'"):
        FmuLink(plant_config=mapping(interface="model-exchange", solver="lsoda"))
    with pytest.raises(BadInputError, match=r"fmu.interface: 'model-exchange', but .* offers only co-simulation"):
        FmuLink(plant_config=dict(MAPPING, fmu={"path": "builtin:wmr_plant", "fmi_version": "3.0",
                                                "interface": "model-exchange"}))


def test_describe_names_the_interface_and_solver():
    with FmuLink(plant_config=mapping(interface="model-exchange", relative_tolerance=1e-9)) as link:
        fmu = link.describe()["fmu"]
    assert (fmu["interface"], fmu["solver"], fmu["relative_tolerance"]) == ("model-exchange", "cvode", 1e-9)


@pytest.mark.slow
def test_case1_closed_loop_on_model_exchange_matches_cosimulation(tmp_path):
    """Case 1's first 8 s (ftc, mass and inertia varying) on the Model Exchange plant (rk4,
    CVode) against the co-simulation plant: the metrics within the solver's tolerance."""
    import json

    docs = {}
    for name, extra in (("cs", ""), ("rk4", 'interface = "model-exchange"\nsolver = "rk4"\n'),
                        ("cvode", 'interface = "model-exchange"\nrelative_tolerance = 1e-10\n')):
        cfg = tmp_path / f"{name}.toml"
        cfg.write_text(DEFAULT_PLANT_CONFIG.read_text().replace('fmi_version = "2.0"', 'fmi_version = "2.0"\n' + extra))
        out = tmp_path / f"{name}.json"
        code, _, err = run_cli("run", "case1", "--plant-config", str(cfg), "--controller", "ftc",
                               "--duration", "8", "--json", str(out))
        assert code == 0, err
        doc = json.loads(out.read_text())
        docs[name] = doc["controllers"]["ftc"]
        assert (doc["plant_info"]["fmu"].get("interface") == "model-exchange") == (name != "cs")
    # the errors are micrometres here (ideal sensing): absolute bounds, from the solver's
    # tolerance (10 x ticks x relative_tolerance x 5 m, the circle's radius) and rounding
    for name, tol in (("rk4", 1e-9), ("cvode", 10 * 8000 * 1e-10 * 5.0)):
        for k in ("rmse_position_m", "max_position_error_m", "rmse_theta_rad"):
            a, b = docs["cs"][k], docs[name][k]
            assert abs(a - b) <= tol, (name, k, a, b)


def test_motor_lag_on_the_own_plant_is_refused_on_model_exchange():
    with pytest.raises(BadInputError, match=r"robot.motor_time_constant_s = 0.005, but the project's plant FMU "
                                            r"has motor lag in co-simulation only"):
        FmuLink(RobotParams(motor_time_constant_s=0.005), plant_config=mapping(interface="model-exchange"))
