"""The fault layer: every kind shows its effect on the signal it touches; same seed, same
run; what a link cannot carry is refused at start."""

import math

import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.config.scenario import load_scenario
from wmr_hil.exceptions import ConfigError, PlantError, UnsupportedChannelError
from wmr_hil.seam.faults import FaultLayer, FaultSpec
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlantLink
from wmr_hil.run.runner import run_scenario
from wmr_hil.control.signals import Measurement

ROBOT = RobotParams()
DT = 1e-3


class Spy(ReferencePlantLink):
    """Reference plant remembering the torques that reached it."""

    def __init__(self, **kw):
        super().__init__(ROBOT, InitialState(v_mps=1.0, omega_radps=0.2), **kw)
        self.got = []

    def exchange(self, tl, tr, dt):
        self.got.append((tl, tr))
        return super().exchange(tl, tr, dt)


def drive(faults, n=200, torques=lambda k: (1.0 + 0.01 * k, -0.5)):
    """Run the layer open-loop for n ticks; returns (layer, spy, seen, true)."""
    spy = Spy()
    layer = FaultLayer(spy, faults, DT, ROBOT)
    layer.start()
    seen, true = [], []
    for k in range(n):
        layer.begin_tick(k * DT)
        m = layer.exchange(*torques(k), DT)
        seen.append(m)
        true.append(layer.true_measurement)
    return layer, spy, seen, true


def F(channel, kind, **kw):
    kw.setdefault("start_s", 0.05)
    kw.setdefault("end_s", 0.15)
    return FaultSpec(channel, kind, **kw)


# -- actuator faults -------------------------------------------------------------------------

def test_loss_of_effectiveness_scales_the_torque_in_its_window():
    _, spy, _, _ = drive([F("tau_left", "loss_of_effectiveness", value=0.5)])
    for k, (tl, tr) in enumerate(spy.got):
        cmd = 1.0 + 0.01 * k
        inside = 0.05 <= k * DT < 0.15
        assert tl == pytest.approx(cmd * 0.5 if inside else cmd)
        assert tr == -0.5


def test_bias_saturation_and_stuck():
    _, spy, _, _ = drive([F("tau_right", "bias", value=0.3)])
    assert spy.got[100][1] == pytest.approx(-0.2) and spy.got[10][1] == -0.5
    _, spy, _, _ = drive([F("tau_left", "saturation", value=1.2)])
    assert spy.got[100][0] == 1.2 and spy.got[10][0] == pytest.approx(1.1)
    _, spy, _, _ = drive([F("tau_left", "stuck")])
    assert [spy.got[k][0] for k in range(50, 150)] == [pytest.approx(1.0 + 0.01 * 49)] * 100
    assert spy.got[150][0] == pytest.approx(2.5)  # released after end_s
    _, spy, _, _ = drive([F("tau_left", "stuck", value=2.0)])
    assert spy.got[60][0] == 2.0


def test_command_dropout_keeps_the_last_delivered_command():
    layer, spy, _, _ = drive([F("tau_left", "dropout", probability=1.0)])
    assert all(spy.got[k][0] == spy.got[49][0] for k in range(50, 150))
    layer, spy, _, _ = drive([F("tau_left", "dropout", probability=0.3, seed=5)])
    lost = layer.stats()["tau_left_dropout"]
    assert 15 <= lost <= 45  # ~30 of 100


# -- sensor faults ---------------------------------------------------------------------------

def test_sensor_bias_drift_and_noise():
    _, _, seen, true = drive([F("x_m", "bias", value=0.25)])
    assert seen[100].x_m - true[100].x_m == pytest.approx(0.25)
    assert seen[10].x_m == true[10].x_m and seen[100].y_m == true[100].y_m
    _, _, seen, true = drive([F("theta_rad", "drift", profile="ramp", slope_per_s=2.0)])
    # sensor faults act at the time of the sample (t + dt): sample 148 is at 0.149 s
    assert seen[148].theta_rad - true[148].theta_rad == pytest.approx(2.0 * (0.149 - 0.05))
    _, _, seen, true = drive([F("v_mps", "noise", value=0.1, end_s=1.0, seed=3)], n=1000)
    e = [s.v_mps - t.v_mps for s, t in zip(seen, true) if 0.05 <= s.t_s < 1.0]
    rms = math.sqrt(sum(x * x for x in e) / len(e))
    assert rms == pytest.approx(0.1, rel=0.1)


def test_sensor_stuck_delay_dropout_nan():
    _, _, seen, true = drive([F("pose", "stuck")])
    assert seen[120].x_m == seen[60].x_m == true[49].x_m and seen[120].v_mps == true[120].v_mps
    _, _, seen, true = drive([F("y_m", "delay", delay_s=0.01)])
    assert seen[100].y_m == true[90].y_m
    _, _, seen, true = drive([F("pose", "dropout", probability=1.0)])
    assert seen[100].theta_rad == true[49].theta_rad
    _, _, seen, _ = drive([F("omega_radps", "nan")])
    assert math.isnan(seen[100].omega_radps) and not math.isnan(seen[10].omega_radps)


def test_encoder_fault_reaches_v_and_omega():
    _, _, seen, true = drive([F("wheel_left_radps", "bias", value=1.0)])
    s, t = seen[100], true[100]
    assert s.wheel_left_radps - t.wheel_left_radps == pytest.approx(1.0)
    assert s.v_mps - t.v_mps == pytest.approx(0.1 * 1.0 / 2)
    assert s.omega_radps - t.omega_radps == pytest.approx(0.1 * 1.0 / (2 * 0.5))


def test_nan_sensor_fault_stops_the_run_safely(case2):
    with pytest.raises(PlantError, match="non-finite") as ei:
        _run_with(case2, [FaultSpec("v_mps", "nan", start_s=0.5)])
    # the sample at 0.5 s (answer to tick 499) is the first NaN: 499 ticks completed
    assert ei.value.result.ticks == 499 and not ei.value.result.completed


def _run_with(sc, extra, duration=1.0):
    from wmr_hil.control.controllers import Controller
    from wmr_hil.run.loop import run_loop
    from wmr_hil.run.runner import build_metrics
    link = ReferencePlantLink(sc.robot, sc.initial)
    ctrl = Controller(sc.controller("ftc"), sc.trajectory, sc.dt_s)
    return run_loop(link, ctrl, sc.faults + extra, sc.dt_s, duration, build_metrics(sc))


# -- bus faults (samples) --------------------------------------------------------------------

def test_bus_loss_drops_command_and_measurement_samples():
    layer, spy, seen, true = drive([F("bus", "loss", probability=1.0)])
    assert all(spy.got[k] == spy.got[49] for k in range(50, 150))
    assert seen[100] is seen[48]  # the controller keeps getting the last sample it had
    layer, _, seen, _ = drive([F("bus", "loss", probability=0.2, end_s=10, seed=11)], n=5000)
    c = layer.stats()
    assert 0.17 < c["meas_loss"] / 4950 < 0.23 and 0.17 < c["cmd_loss"] / 4950 < 0.23


def test_burst_loss_comes_in_bursts():
    layer, _, seen, _ = drive([F("bus", "burst_loss", probability=0.01, burst_length=20,
                                 end_s=10, seed=2)], n=5000)
    runs, cur = [], 0
    for a, b in zip(seen, seen[1:]):
        if b is a:
            cur += 1
        elif cur:
            runs.append(cur)
            cur = 0
    assert runs and min(runs) >= 19  # every loss is a burst of 20 (merged when they touch)


def test_bus_delay_and_reorder():
    _, spy, seen, true = drive([F("bus", "delay", delay_s=0.005)])
    assert seen[100].t_s == true[95].t_s
    assert spy.got[100][0] == pytest.approx(1.0 + 0.01 * 95)
    layer, _, seen, true = drive([F("bus", "reorder", probability=1.0)], n=120)
    ts = [m.t_s for m in seen]
    assert any(b < a for a, b in zip(ts, ts[1:]))  # an older sample after a newer one
    assert layer.stats()["meas_reordered"] > 0


def test_corruption_is_counted_and_the_sample_dropped():
    layer, _, seen, _ = drive([F("bus", "corruption", probability=0.5, seed=1)])
    assert layer.stats()["meas_corruption"] > 20


# -- determinism, refusal, config ------------------------------------------------------------

def test_same_seed_same_run_other_seed_other_run(tmp_path):
    sc = load_scenario(SCENARIOS / "frame_loss_20.toml")
    a = run_scenario(sc, "ftc", "reference", duration_s=10.0)
    b = run_scenario(sc, "ftc", "reference", duration_s=10.0)
    assert a.metrics == b.metrics and a.extra["faults"] == b.extra["faults"]
    text = (SCENARIOS / "frame_loss_20.toml").read_text().replace("seed = 1", "seed = 2")
    (tmp_path / "s.toml").write_text(text)
    c = run_scenario(load_scenario(tmp_path / "s.toml", robot_path=SCENARIOS.parent / "robot.toml",
                                   controllers_path=SCENARIOS.parent / "controllers.toml"),
                     "ftc", "reference", duration_s=10.0)
    assert c.extra["faults"] != a.extra["faults"]


def test_can_only_faults_are_refused_elsewhere():
    with pytest.raises(UnsupportedChannelError, match="bus_off exist only on a CAN bus"):
        FaultLayer(ReferencePlantLink(ROBOT, InitialState()), [FaultSpec("bus", "bus_off")], DT)
    code, out, err = run_cli("run", str(SCENARIOS / "bus_off.toml"), "--plant", "reference")
    assert code != 0 and "only on a CAN bus" in err


def test_plant_fault_on_a_plant_without_the_channel_is_refused():
    link = ReferencePlantLink(ROBOT, InitialState())
    link.plant_channels = frozenset({"delta_mass_kg"})
    with pytest.raises(UnsupportedChannelError, match="v_loss_frac"):
        FaultLayer(link, [FaultSpec("v_loss_frac", "plant", value=0.1)], DT)


@pytest.mark.parametrize("entry,frag", [
    ('channel = "tau_left"\nkind = "noise"', "does not apply to actuator channel"),
    ('channel = "bus"\nkind = "loss"', "faults[0].probability"),
    ('channel = "y_m"\nkind = "delay"', "faults[0].delay_s"),
    ('channel = "warp"\nkind = "bias"', "faults[0].channel: unknown 'warp'"),
    ('channel = "bus"\nkind = "loss"\nprobability = 1.5', "probability"),
    ('channel = "x_m"\nkind = "bias"\nprofile = "v_proportional_sinusoid"',
     "applies to the loss-fraction channels"),
])
def test_bad_fault_declarations(tmp_path, entry, frag):
    text = (SCENARIOS / "case1.toml").read_text() + f"\n[[faults]]\n{entry}\n"
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ConfigError) as ei:
        load_scenario(tmp_path / "bad.toml", robot_path=SCENARIOS.parent / "robot.toml",
                      controllers_path=SCENARIOS.parent / "controllers.toml")
    assert frag in str(ei.value)


def test_model_error_must_be_a_plant_channel(tmp_path):
    text = (SCENARIOS / "case1.toml").read_text() + '\n[[model_error]]\nchannel = "x_m"\nkind = "bias"\n'
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(ConfigError, match=r"model_error\[2\].channel: model error acts on plant channels"):
        load_scenario(tmp_path / "bad.toml", robot_path=SCENARIOS.parent / "robot.toml",
                      controllers_path=SCENARIOS.parent / "controllers.toml")


def test_injected_faults_are_recorded_beside_the_signals(tmp_path):
    from wmr_hil.run.recording import load_recording
    sc = load_scenario(SCENARIOS / "encoder_bias.toml")
    run_scenario(sc, "ftc", "reference", record_dir=tmp_path, duration_s=9.0)
    _, c = load_recording(tmp_path / "encoder_bias_ftc_reference.csv")
    i = 8500
    assert c["wheel_left_radps"][i] - (c["v_true_mps"][i] + 0.5 * c["omega_true_radps"][i]) / 0.1 \
        == pytest.approx(0.5)
    sc = load_scenario(SCENARIOS / "wheel_half_torque.toml")
    run_scenario(sc, "ipid", "reference", record_dir=tmp_path, duration_s=9.0)
    _, c = load_recording(tmp_path / "wheel_half_torque_ipid_reference.csv")
    assert c["tau_left_applied_nm"][i] == pytest.approx(0.5 * c["tau_left_nm"][i])
