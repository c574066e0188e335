"""Every realisation exact: each of the four plant channels native, emulated or refused, in
every combination, moves the rigid-body plant exactly as the all-native run does (issue 19:
a native mass beside an emulated inertia was counted twice)."""

from __future__ import annotations

import itertools
import math

import pytest

from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.control.signals import PLANT_CHANNELS
from wmr_hil.exceptions import BadInputError, UnsupportedChannelError
from wmr_hil.seam.faults import FaultLayer
from wmr_hil.seam.realise import EMULABLE
from wmr_hil.seam.reference import ReferencePlantLink

ROBOT = RobotParams()
DT = 2e-3  # the exactness does not depend on the step; half the ticks of 1 ms
T_END_S = 8.2  # case 2's velocity losses start at 8 s


def offering(channels: frozenset[str]) -> type[ReferencePlantLink]:
    """The reference plant with only ``channels`` as inputs (a plant of another make)."""
    return type("Offering", (ReferencePlantLink,), {"plant_channels": channels})


def torques(t: float) -> tuple[float, float]:
    """An open-loop command that drives, turns both ways and brakes."""
    return 0.6 + 0.4 * math.sin(1.3 * t), 0.5 + 0.4 * math.cos(0.9 * t)


def trace(channels: frozenset[str], specs) -> tuple[FaultLayer, list[tuple[float, ...]]]:
    layer = FaultLayer(offering(channels)(ROBOT, InitialState()), specs, DT, robot=ROBOT)
    layer.start()
    rows = []
    for k in range(int(round(T_END_S / DT))):
        t = k * DT
        layer.begin_tick(t)
        layer.exchange(*torques(t), DT)
        m = layer.true_measurement
        rows.append((m.x_m, m.y_m, m.theta_rad, m.v_mps, m.omega_radps,
                     m.wheel_left_radps, m.wheel_right_radps))
    return layer, rows


@pytest.fixture(scope="module")
def native(case2):
    """case 2's plant specs, and the all-native run of each subset of them (computed once)."""
    specs = [f for f in case2.faults if f.category == "plant"]
    assert {f.channel for f in specs} == set(PLANT_CHANNELS)  # case 2 uses all four
    runs: dict[frozenset[str], list] = {}

    def run(used: frozenset[str]) -> list:
        if used not in runs:
            layer, runs[used] = trace(frozenset(PLANT_CHANNELS), [f for f in specs if f.channel in used])
            assert sorted(layer.realisation.native) == sorted(used) and not layer.realisation.emulated
        return runs[used]

    return specs, run


@pytest.mark.parametrize("offered", [frozenset(c) for n in range(5)
                                     for c in itertools.combinations(PLANT_CHANNELS, n)],
                         ids=lambda s: "+".join(sorted(s)) or "none")
def test_every_combination_equals_the_all_native_run(native, offered):
    specs, run = native
    want = run(frozenset(PLANT_CHANNELS))
    missing = set(PLANT_CHANNELS) - offered
    refused = missing - set(EMULABLE)
    if refused:  # the velocity losses cannot be emulated: refused, naming each of them
        with pytest.raises(UnsupportedChannelError) as ei:
            trace(offered, specs)
        assert isinstance(ei.value, BadInputError)
        msg = str(ei.value)
        for ch in PLANT_CHANNELS:
            assert (f": {ch} (" in msg) == (ch in refused), (ch, msg)
        # without the refused channels the rest runs, and equals the all-native run's
        # model-error part (checked against a native run of the same specs)
        specs = [f for f in specs if f.channel not in refused]
        want = run(frozenset(PLANT_CHANNELS) - refused)
    layer, got = trace(offered, specs)
    r = layer.realisation
    assert sorted(r.emulated) == sorted(missing - refused)
    assert sorted(r.native) == sorted({f.channel for f in specs} & offered)
    scale = [max(abs(row[i]) for row in want) for i in range(7)]
    worst = max(abs(a - b) / scale[i] for ra, rb in zip(want, got) for i, (a, b) in enumerate(zip(ra, rb)))
    # emulation is m/(m + dm) on the torque sum instead of 1/(m + dm) in the plant: the
    # same real number, rounded differently; over 10 000 RK4 steps that stays near 1e-13
    assert worst <= 1e-11, (sorted(offered), worst)
    for ch in missing - refused:  # emulated: the plant's own input never moved
        assert getattr(layer.inner.plant, layer.inner._attr[ch]) == 0.0


def test_native_mass_with_emulated_inertia_scales_only_the_torque_difference(native):
    """The defect of issue 19 at one tick: the torque sum reaches the plant unscaled."""
    specs, _ = native
    mass_inertia = [f for f in specs if f.channel in EMULABLE]
    layer = FaultLayer(offering(frozenset({"delta_mass_kg"}))(ROBOT, InitialState()), mass_inertia, DT,
                       robot=ROBOT)
    sent = []
    inner_exchange = layer.inner.exchange
    layer.inner.exchange = lambda tl, tr, dt: (sent.append((tl, tr)), inner_exchange(tl, tr, dt))[1]
    layer.start()
    t = 2.0  # both sinusoids away from zero
    layer.begin_tick(t)
    layer.exchange(4.0, 1.0, DT)
    dm, di = layer.injected["delta_mass_kg"], layer.injected["delta_inertia_kgm2"]
    assert dm != 0.0 and di != 0.0
    assert layer.inner.plant.dm == dm  # native: through the plant's input
    (tl, tr), = sent
    i = ROBOT.inertia_kgm2
    assert tl + tr == pytest.approx(5.0, rel=1e-15)
    assert tl - tr == pytest.approx(3.0 * i / (i + di), rel=1e-15)


@pytest.mark.fmu
@pytest.mark.parametrize("mapped", [("delta_mass_kg",), ("delta_inertia_kgm2",), ()],
                         ids=["mass-only", "inertia-only", "neither"])
def test_third_party_fmu_with_a_native_mass_and_no_inertia_input(tmp_path, case1, mapped):
    """ACME DiffDrive 3000 (tests/fmu_thirdparty) mapped with only some of its payload
    inputs (the rest emulated) moves as with both mapped, to rounding."""
    import tomllib

    from conftest import ROOT
    from wmr_hil.bridges.fmu import FmuLink
    from wmr_hil.seam.fmubuild import cached_fmu

    third = ROOT / "tests" / "fmu_thirdparty"
    doc = tomllib.loads((third / "thirdparty.toml").read_text())
    doc["fmu"]["path"] = str(cached_fmu(third, "3.0"))
    both = dict(doc)
    part = dict(doc, plant_channels={k: v for k, v in doc["plant_channels"].items() if k in mapped})
    specs = [f for f in case1.faults if f.category == "plant"]
    runs = []
    for mp in (both, part):
        layer = FaultLayer(FmuLink(ROBOT, InitialState(), plant_config=mp), specs, DT, robot=ROBOT)
        assert sorted(layer.realisation.native) == sorted(mp["plant_channels"])
        try:
            layer.start()
            rows = []
            for k in range(3000):
                t = k * DT
                layer.begin_tick(t)
                m = layer.exchange(*torques(t), DT)
                rows.append((m.x_m, m.y_m, m.theta_rad, m.v_mps, m.omega_radps))
        finally:
            layer.shutdown()
        runs.append(rows)
    want, got = runs
    scale = [max(abs(row[i]) for row in want) for i in range(5)]
    worst = max(abs(a - b) / scale[i] for ra, rb in zip(want, got) for i, (a, b) in enumerate(zip(ra, rb)))
    assert worst <= 1e-9, worst


@pytest.mark.fmu
@pytest.mark.slow
def test_case2_interface_on_a_plant_with_only_a_native_mass_isolates_as_our_own(tmp_path, monkeypatch):
    """Issue 19's symptom: with the mass counted twice, case2_interface isolated "right drive
    torque" 2.9 s before any fault. ACME with only its payload-mass input mapped (inertia
    emulated) now detects and isolates as our own FMU, with the same metrics to 1e-6."""
    import json

    from conftest import ROOT, run_cli
    from wmr_hil.seam.fmubuild import cached_fmu

    third = ROOT / "tests" / "fmu_thirdparty"
    monkeypatch.setenv("WMR_HIL_ACME_FMU", str(cached_fmu(third, "3.0")))
    text = (third / "thirdparty.toml").read_text()
    inertia = 'delta_inertia_kgm2 = { variable = "payloadInertia_kgcm2", scale = 10000.0 }\n'
    assert inertia in text
    mass_only = tmp_path / "acme_mass_only.toml"
    mass_only.write_text(text.replace(inertia, ""))
    rows = {}
    for name, extra in (("own", ()), ("acme", ("--plant-config", str(mass_only)))):
        out = tmp_path / f"{name}.json"
        code, _, err = run_cli("compare", "case2_interface", "--controllers-list", "ftc", "--json", str(out), *extra)
        assert code == 0, err
        doc = json.loads(out.read_text())
        rows[name] = doc["controllers"]["ftc"]
    assert doc["realisation"]["delta_mass_kg"]["how"] == "native"
    assert doc["realisation"]["delta_inertia_kgm2"]["how"] == "emulated"
    own, acme = rows["own"], rows["acme"]
    for k in ("isolation_channel", "isolation_time_s", "fault_detection_time_s", "missed_detections"):
        assert acme[k] == own[k], (k, own[k], acme[k])
    assert own["isolation_time_s"] >= 8.0  # after the fault's onset
    for k in ("rmse_position_m", "max_position_error_m"):
        assert abs(acme[k] - own[k]) <= 1e-6 * own[k], (k, own[k], acme[k])
