"""One scenario file, four links, no change: case 2 expressed through the fault layer gives
the same metrics on the reference plant, the FMU, CAN (lockstep) and zenoh (lockstep).

Tolerances: the FMU runs the same arithmetic (1e-9 relative); zenoh carries float64
(1e-9); CAN carries float32 on the wire (torques, wheel speeds, pose), so its metrics
agree to 1e-4 relative and the observer's RMS errors to 5e-5 absolute."""

import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.config.scenario import load_scenario
from wmr_hil.exceptions import UnsupportedChannelError
from wmr_hil.run.runner import run_scenario

TOL = {"fmu": (1e-9, 1e-12), "zenoh": (1e-9, 1e-12), "can": (1e-4, 5e-5)}


@pytest.fixture(scope="module")
def reference(case2):
    return run_scenario(case2, "ftc", "reference")


@pytest.mark.slow
@pytest.mark.fmu
@pytest.mark.parametrize("plant", [
    "fmu",
    pytest.param("can", marks=pytest.mark.can),
    pytest.param("zenoh", marks=pytest.mark.zenoh),
])
def test_case2_same_metrics_on_every_link(case2, reference, plant):
    res = run_scenario(case2, "ftc", plant)
    rel, abs_ = TOL[plant]
    assert res.completed and res.ticks == reference.ticks
    for k, v in reference.metrics.items():
        if v is None:
            assert res.metrics[k] is None
        else:
            assert res.metrics[k] == pytest.approx(v, rel=rel, abs=1e-12), k
    for k in ("fault_onset_s", "fault_detection_time_s", "isolation_channel"):
        assert res.observer[k] == reference.observer[k], k
    for k in ("rmse_dv_estimate_mps", "rmse_domega_estimate_radps"):
        assert res.observer[k] == pytest.approx(reference.observer[k], rel=rel, abs=abs_), k


@pytest.mark.fmu
@pytest.mark.can
@pytest.mark.slow  # 15 s of CAN lockstep before the bus-off; test_can_faults has it on the bus
def test_bus_off_on_can_stops_the_run_safely(tmp_path):
    code, out, err = run_cli("run", str(SCENARIOS / "bus_off.toml"), "--plant", "can",
                             "--duration", "16", "--json", str(tmp_path / "b.json"))
    assert code == 1
    assert "bus-off" in err and "t = 15.0" in err
    import json
    doc = json.loads((tmp_path / "b.json").read_text())
    assert not doc["completed"] and 14990 <= doc["ticks"] <= 15001


@pytest.mark.zenoh
@pytest.mark.fmu  # the zenoh node serves the FMU
def test_can_only_faults_are_refused_on_zenoh_at_start():
    sc = load_scenario(SCENARIOS / "bus_off.toml")
    with pytest.raises(UnsupportedChannelError, match="only on a CAN bus; link 'zenoh'"):
        run_scenario(sc, "ftc", "zenoh", duration_s=1.0)


@pytest.mark.slow
def test_compare_over_the_catalogue(tmp_path):
    import json
    files = [SCENARIOS / f"{n}.toml" for n in (
        "wheel_half_torque", "encoder_bias", "pose_dropouts", "frame_loss_20", "bus_delay_5ms",
        "bus_off")]
    code, out, err = run_cli("compare", *map(str, files), "--plant", "reference",
                             "--json", str(tmp_path / "cat.json"))
    # bus_off cannot be realised on the reference plant: reported, the others run, and the
    # exit code says bad input (2)
    assert code == 2 and "bus_off on plant 'reference': refused at start" in out
    doc = json.loads((tmp_path / "cat.json").read_text())
    by = {d["scenario"]: d for d in doc["scenarios"]}
    assert set(by) == {f.stem for f in files}
    assert "refused" in by["bus_off"]
    for name in ("wheel_half_torque", "encoder_bias", "pose_dropouts"):
        assert "detected [s]  isolated" in out
        for c in ("pid", "ipid", "ftc"):
            assert by[name]["controllers"][c]["completed"]
    # isolation names the faulty wheel
    assert by["wheel_half_torque"]["controllers"]["ipid"]["isolation_channel"] == "left drive torque"
    assert by["encoder_bias"]["controllers"]["ftc"]["isolation_channel"].startswith("left wheel speed")
    assert by["encoder_bias"]["controllers"]["ftc"]["detection_time_s"] >= 8.0


@pytest.mark.fmu
@pytest.mark.can
def test_error_frame_through_the_fault_layer_stops_a_can_run(tmp_path):
    text = (SCENARIOS / "bus_off.toml").read_text().replace('kind = "bus_off"\nstart_s = 15.0',
                                                             'kind = "error_frame"\nstart_s = 2.0')
    assert 'kind = "error_frame"' in text
    (tmp_path / "ef.toml").write_text(text)
    sc = load_scenario(tmp_path / "ef.toml", robot_path=SCENARIOS.parent / "robot.toml",
                       controllers_path=SCENARIOS.parent / "controllers.toml")
    from wmr_hil.exceptions import LinkOperationError
    with pytest.raises(LinkOperationError, match="error frame received .*bus error") as ei:
        run_scenario(sc, "ftc", "can", duration_s=3.0)
    res = ei.value.result
    assert not res.completed and res.ticks == 2000
    assert res.extra["faults"] == {"can_error_frame": 1}


@pytest.mark.can
@pytest.mark.slow
@pytest.mark.fmu
def test_bus_faults_act_on_can_frames_in_a_wall_clock_run(tmp_path):
    """In a wall-clock CAN run the fault layer's bus faults go to the python-can bus
    wrapper: frames are lost both ways and the link sees the gaps (functional checks;
    no timing is asserted)."""
    text = (SCENARIOS / "frame_loss_20.toml").read_text().replace("start_s = 8.0", "start_s = 0.5")
    (tmp_path / "fl.toml").write_text(text)
    sc = load_scenario(tmp_path / "fl.toml", robot_path=SCENARIOS.parent / "robot.toml",
                       controllers_path=SCENARIOS.parent / "controllers.toml")
    res = run_scenario(sc, "ftc", "can", {"plant": "reference"}, duration_s=2.0, realtime=True,
                       handle_signals=False, watchdog_timeout_s=1.0)
    f = res.extra["faults"]
    assert f["rx_loss"] > 100 and f["tx_loss"] > 100  # ~20 % of ~4 frames/tick over 1.5 s
    assert "meas_loss" not in f and "cmd_loss" not in f  # frames, not samples
    assert res.completed and res.extra.get("stale_ticks", 0) > 0
