"""Every shipped scenario on two third-party plant FMUs, through their mapping files alone.

- ``tests/fmu_thirdparty`` (ACME DiffDrive 3000, FMI 3.0): mm / deg / rpm / mN.m, the
  usual wheel convention, payload inputs (the mass and inertia are native), no fault inputs;
- ``tests/fmu_zephyr`` (Zephyr DD-2, FMI 2.0): dotted names, mm / mm/s / deg / deg/s /
  rpm / mN.m, the usual wheel convention with a mirrored right motor, a wrapped heading,
  its own RK4 step, and no plant-side inputs at all (the mass and inertia are emulated).

Each run either equals our own FMU's within the tolerances below, or is refused with
exit 2 and a message that says why. Counted in docs/faults.md ("Any plant")."""

from __future__ import annotations

import pytest

from conftest import ROOT, run_cli
from wmr_hil.config.scenario import load_scenario
from wmr_hil.exceptions import BadInputError
from wmr_hil.seam.fmubuild import cached_fmu
from wmr_hil.resources import packaged_scenarios
from wmr_hil.run.runner import compare

PLANTS = {
    "acme": (ROOT / "tests" / "fmu_thirdparty", "3.0", "thirdparty.toml", "WMR_HIL_ACME_FMU"),
    "zephyr": (ROOT / "tests" / "fmu_zephyr", "2.0", "zephyr.toml", "WMR_HIL_ZEPHYR_FMU"),
}
RUNS, REFUSED = "runs", "refused"

#: the outcome of every shipped scenario on (acme, zephyr). A scenario added to
#: configs/scenarios needs its row here.
OUTCOMES: dict[str, tuple[str, str]] = {
    "bus_delay_5ms": (RUNS, RUNS),
    "bus_off": (REFUSED, REFUSED),          # CAN only (also refused on our own FMU)
    "case1": (RUNS, RUNS),
    "case2": (REFUSED, REFUSED),            # the paper's velocity losses need plant inputs
    "case2_interface": (RUNS, RUNS),        # case 2's fault study at the interface
    "encoder_bias": (RUNS, RUNS),
    "frame_loss_20": (RUNS, RUNS),
    "pose_dropouts": (RUNS, RUNS),
    "wheel_half_torque": (RUNS, RUNS),
    "wheel_stuck": (RUNS, RUNS),
    # real sensing (issue 11): the sensors are on the controller's side, so what decides
    # is the plant side: the velocity losses are refused as in case 2 ...
    "case2_lidar": (REFUSED, REFUSED),
    "case2_mocap": (REFUSED, REFUSED),
    "case2_ramp_lidar": (REFUSED, REFUSED),
    "v_loss_ramp_lidar": (REFUSED, REFUSED),
    "case1_lidar": (RUNS, RUNS),
    "fault_free_1h_lidar": (RUNS, RUNS),    # (its first LONG_S seconds here)
    # ... and a robot with friction and motor lag needs a plant that sets them
    "case1_realistic": (REFUSED, REFUSED),
    "circle_half_torque_realistic": (REFUSED, REFUSED),
}
#: the robustness variants (issue 24: a plant robot other than the controllers' model, a
#: noise model other than the truth, gyro drift, coarse localisation): on the plant side
#: they are case 2's lidar study (the velocity losses: refused) or the fault-free hour
#: (runs; the radii at the seam, mass and track through the plant's parameters)
VARIANTS = ("coarse", "gyro_drift", "left_plus2", "noise_double", "noise_half", "outliers",
            "radius_minus2", "radius_plus2", "right_minus2", "track_plus2")
OUTCOMES.update({f"case2_lidar_{v}": (REFUSED, REFUSED) for v in VARIANTS})
OUTCOMES.update({f"fault_free_1h_lidar_{v}": (RUNS, RUNS) for v in VARIANTS})
#: a scenario longer than this runs its first LONG_S seconds here (the 1 h run: CI budget);
#: the fault-free hour's variants their first VARIANT_S (their sensing and robot differ,
#: the plant side is the same: CI budget)
LONG_S = 40.0
VARIANT_S = 5.0
#: what a refusal's message must name (the fault, and where the fix goes)
WHY = {
    "bus_off": ("faults[0]: bus fault(s) bus_off exist only on a CAN bus", "--plant can"),
    "case2": ("faults[0]: v_loss_frac", "faults[1]: omega_loss_frac",
              "cannot be emulated at the interface", "under [plant_channels] in"),
    "v_loss_ramp_lidar": ("faults[0]: v_loss_frac", "cannot be emulated at the interface"),
    "case1_realistic": ("robot: wheel_viscous_friction_nms = 0.01", "not realised by plant 'fmu'",
                        "map them under [parameters]"),
}
for _n in ("case2_lidar", "case2_mocap", "case2_ramp_lidar", *(f"case2_lidar_{v}" for v in VARIANTS)):
    WHY[_n] = WHY["case2"]
WHY["circle_half_torque_realistic"] = WHY["case1_realistic"]

#: tolerances against our own FMU. Metrics (RMS and max errors) agree to REL: the plants
#: differ only in rounding (units, wheel order, integration order; Zephyr also its own RK4
#: step of 0.25 ms). Detection is the same tick (DETECT_S, half a tick): the threshold
#: detector has its margin (wmr_hil/control/metrics.py; encoder_bias's estimate settles at twice
#: the threshold, where it used to settle *at* it and rounding decided the tick, 2 ms
#: apart on Zephyr).
REL = 1e-6
DETECT_S = 0.0005
#: runs whose controller is discontinuous where the trajectory goes: a rounding-level
#: difference flips a saturation branch and the runs part (pid under a 5 ms delay sits on
#: its torque limit, +-20 N m, on 13 % of the ticks)
LOOSE = {("bus_delay_5ms", "pid"): 1e-2}
#: real sensing: a rounding-level difference in a wheel's angle flips an encoder count now
#: and then (16-bit counts: 0.1 rad/s for one tick), and the runs part by ~1e-4
LOOSE.update({(n, c): 1e-3 for n in ("case1_lidar", "fault_free_1h_lidar",
                                      *(f"fault_free_1h_lidar_{v}" for v in VARIANTS))
              for c in ("pid", "ipid", "ftc")})
METRICS = ("rmse_x_m", "rmse_y_m", "rmse_theta_rad", "rmse_position_m", "max_position_error_m",
           "rmse_position_after_fault_m")
CONTROLLERS = ("pid", "ipid", "ftc")


@pytest.fixture(scope="module")
def mappings():
    """Each plant's mapping file, its FMU path variable set (as a user would)."""
    mp = pytest.MonkeyPatch()
    out = {}
    for name, (src, version, toml, var) in PLANTS.items():
        mp.setenv(var, str(cached_fmu(src, version)))
        out[name] = str(src / toml)
    yield out
    mp.undo()


@pytest.fixture(scope="module")
def runs(mappings):
    """compare() of a scenario on a plant ("own" or a third-party one), once per module;
    a refusal is kept as its exception."""
    cache = {}

    def get(name, plant="own"):
        if (name, plant) not in cache:
            opts = None if plant == "own" else {"plant_config": mappings[plant]}
            try:
                sc = load_scenario(packaged_scenarios()[name])
                limit = VARIANT_S if name.startswith("fault_free_1h_lidar_") else LONG_S
                if sc.duration_s > limit:
                    sc.duration_s = limit
                cache[name, plant] = compare(sc, CONTROLLERS, "fmu", opts)
            except BadInputError as exc:
                cache[name, plant] = exc
        return cache[name, plant]
    return get


def test_the_outcome_table_covers_every_shipped_scenario():
    assert set(OUTCOMES) == set(packaged_scenarios()), \
        "a scenario was added or removed: give it its row in OUTCOMES (issue 10)"
    counts = {p: sum(o[i] == RUNS for o in OUTCOMES.values()) for i, p in enumerate(PLANTS)}
    # of 38; both refuse bus_off, the velocity losses and the robot with friction
    assert counts == {"acme": 20, "zephyr": 20}


def _check_equal(name, plant, doc, ref):
    assert doc["plant_info"]["fmu"]["model_name"] in ("ACME DiffDrive 3000", "Zephyr DD-2")
    for c in CONTROLLERS:
        got, want = doc["controllers"][c], ref["controllers"][c]
        assert got["completed"] == want["completed"] and got["ticks"] == want["ticks"]
        rel = LOOSE.get((name, c), REL)
        for k in METRICS:
            if want[k] is None:
                assert got[k] is None, (plant, c, k)
            else:
                assert got[k] == pytest.approx(want[k], rel=rel, abs=1e-12), (plant, c, k)
        assert got["isolation_channel"] == want["isolation_channel"], (plant, c)
        if want["detection_time_s"] is None:
            assert got["detection_time_s"] is None, (plant, c)
        else:
            assert got["detection_time_s"] == pytest.approx(want["detection_time_s"], abs=DETECT_S)


@pytest.mark.slow
@pytest.mark.fmu
@pytest.mark.parametrize("name", sorted(OUTCOMES))
def test_every_shipped_scenario_on_both_third_party_plants(name, mappings, runs):
    for i, plant in enumerate(PLANTS):
        expected = OUTCOMES[name][i]
        doc = runs(name, plant)
        if expected == RUNS:
            ref = runs(name)  # our own FMU's compare, only where there is one to compare with
            assert not isinstance(ref, Exception), ref
            assert not isinstance(doc, Exception), doc
            _check_equal(name, plant, doc, ref)
            emulated = {c for c, r in doc["realisation"].items() if r["how"] == "emulated"}
            # ACME carries a payload (native mass and inertia); Zephyr has no such inputs
            assert emulated == (set() if plant == "acme" else set(doc["realisation"]))
        else:
            assert isinstance(doc, BadInputError), f"{name} on {plant}: expected a refusal"
            for frag in WHY[name]:
                assert frag in str(doc), (plant, frag)
            code, _, err = run_cli("run", name, "--plant-config", mappings[plant])
            assert code == 2 and "Traceback" not in err and WHY[name][0] in err


@pytest.mark.slow
@pytest.mark.fmu
def test_interface_fault_study_shows_the_proposed_controllers_advantage_everywhere(runs):
    """case2_interface: torque faults at the interface; ftc (like ipid, whose F_hat absorbs
    a drive's torque loss) is far better than pid after the fault on every plant."""
    for plant in ("own", *PLANTS):
        c = runs("case2_interface", plant)["controllers"]
        assert c["ftc"]["rmse_position_after_fault_m"] < 0.02 * c["pid"]["rmse_position_after_fault_m"]
        assert c["ftc"]["rmse_position_after_fault_m"] < 1.05 * c["ipid"]["rmse_position_after_fault_m"]


@pytest.mark.fmu
def test_zephyr_is_a_valid_fmi2_fmu_and_its_mapping_validates(mappings):
    from fmpy.validation import validate_fmu
    src, version, _, _ = PLANTS["zephyr"]
    assert validate_fmu(str(cached_fmu(src, version))) == []
    for plant in PLANTS:
        code, out, err = run_cli("validate", mappings[plant])
        assert code == 0 and "ok (plant mapping)" in out and "warning" not in err, err
