"""The command line with the real-drive profiles: --plant can --link-config cia402/odrive out
of the box, --can-log for any profile, the pose source stated, wmr-hil drives check."""

from __future__ import annotations

import json

import can
import cantools
import pytest

from conftest import run_cli
from wmr_hil.bridges.can.settings import CAN_CONFIG_DIR, DEFAULT_DBC
from wmr_hil.resources import config_path

SCENARIOS = config_path("scenarios")

from drives_helpers import link_config  # noqa: E402

pytestmark = pytest.mark.can


@pytest.mark.fmu
@pytest.mark.parametrize("profile", ("cia402", "odrive", "can"))
def test_run_out_of_the_box_with_a_frame_log_and_the_pose_source_stated(tmp_path, profile):
    cfg = str(CAN_CONFIG_DIR / f"{profile}.toml")
    log, out = tmp_path / "bus.blf", tmp_path / "out.json"
    code, stdout, err = run_cli("run", "case2", "--plant", "can", "--link-config", cfg, "--duration", "0.3",
                                "--can-log", str(log), "--json", str(out), "--record", str(tmp_path / "rec"))
    assert code == 0, err
    name = "wmr" if profile == "can" else profile
    assert f"CAN: profile {name}, lockstep, virtual 'vcan0'; pose source can (localisation node" in stdout
    doc = json.loads(out.read_text())
    assert doc["plant_info"]["profile"] == name and doc["plant_info"]["pose_source"] == "can"
    meta = json.loads(next((tmp_path / "rec").glob("*.meta.json")).read_text())
    assert meta["plant"]["pose_source"] == "can" and meta["plant"]["profile"] == name
    frames = list(can.LogReader(str(log)))
    assert len(frames) > 300 * 4
    ids = {f.arbitration_id for f in frames}
    if profile == "cia402":
        assert {0x080, 0x201, 0x202, 0x181, 0x182, 0x183, 0x283} <= ids
    elif profile == "odrive":
        assert {0x0E, 0x2E, 0x09, 0x29, 0x183, 0x283} <= ids
    else:
        db = cantools.database.load_file(str(DEFAULT_DBC))
        assert db.get_message_by_name("TorqueCmd").frame_id in ids


@pytest.mark.fmu
def test_compare_writes_one_frame_log_per_controller_and_odometry_is_stated(tmp_path):
    cfg = link_config(tmp_path, "odrive", pose={"source": "odometry"})
    log = tmp_path / "bus.asc"
    sc = tmp_path / "case1.toml"  # case 1, shortened to 0.5 s (the full one is 40 s)
    sc.write_text((SCENARIOS / "case1.toml").read_text(encoding="utf-8").replace(
        "duration_s = 40.0", "duration_s = 0.5").replace("start_s = 5.0", "start_s = 0.1"), encoding="utf-8")
    code, stdout, err = run_cli("compare", str(sc), "--plant", "can", "--link-config", str(cfg),
                                "--can-log", str(log), "--controllers-list", "pid,ftc",
                                "--robot", str(SCENARIOS.parent / "robot.toml"),
                                "--controllers", str(SCENARIOS.parent / "controllers.toml"))
    assert code == 0, err
    assert "pose source odometry (the state estimator's wheel odometry from the drives' position)" in stdout
    assert (tmp_path / "bus_case1_pid.asc").is_file() and (tmp_path / "bus_case1_ftc.asc").is_file()


def test_can_log_refused_off_can_and_with_a_bad_suffix(tmp_path):
    code, _, err = run_cli("run", "case1", "--plant", "reference", "--can-log", str(tmp_path / "x.blf"))
    assert code == 2 and "--can-log: plant 'reference' has no CAN bus" in err
    code, _, err = run_cli("run", "case1", "--plant", "can", "--can-log", str(tmp_path / "x.txt"))
    assert code == 2 and "--can-log: must end in .blf, .asc or .log" in err


@pytest.mark.parametrize("profile", ("cia402", "odrive"))
def test_drives_check_reports_each_drive_and_stops(tmp_path, profile):
    out = tmp_path / "check.json"
    code, stdout, err = run_cli("drives", "check", "--link-config", str(CAN_CONFIG_DIR / f"{profile}.toml"),
                                "--plant", "reference", "--json", str(out))
    assert code == 0, err
    assert f"{profile} drive left (node" in stdout and f"{profile} drive right (node" in stdout
    rep = json.loads(out.read_text())
    assert len(rep["drives"]) == 2
    if profile == "cia402":
        assert all(d["state"] == "OPERATION ENABLED" and d["mode"] == 10 and d["heartbeat_ms"] == 50
                   and d["nmt_state"] == "OPERATIONAL" for d in rep["drives"])
    else:
        assert all(d["axis_state"] == "CLOSED_LOOP_CONTROL" for d in rep["drives"])


def test_drives_check_names_a_drive_that_does_not_come_up(tmp_path):
    cfg = link_config(tmp_path, "cia402", sim={"misbehave": {"right": "wrong_mode"}},
                      cia402={"state_timeout_s": 0.2})
    code, _, err = run_cli("drives", "check", "--link-config", str(cfg), "--plant", "reference")
    assert code == 1 and "cia402 drive right (node 2): 0x6061 shows mode 9, not 10" in err


def test_validate_recognises_the_drive_configs_and_the_odrive_dbcs():
    files = [str(CAN_CONFIG_DIR / n) for n in ("cia402.toml", "odrive.toml", "odrive_cansimple_0_5.dbc",
                                              "odrive_cansimple_0_6.dbc")]
    code, out, err = run_cli("validate", *files)
    assert code == 0, err
    assert "left node 1 (direction +1, gear 10), right node 2 (direction -1, gear 10); pose from localisation node 3" in out
    assert "ODrive CAN Simple, firmware 0.5 layout" in out and "firmware 0.6 layout" in out


def test_drives_check_on_odrive_0_6_asks_each_axis_for_its_errors(tmp_path):
    cfg = link_config(tmp_path, "odrive", odrive={"firmware": "0.6"})
    out = tmp_path / "check.json"
    code, stdout, err = run_cli("drives", "check", "--link-config", str(cfg), "--plant", "reference",
                                "--json", str(out))
    assert code == 0, err
    rep = json.loads(out.read_text())
    assert [d["active_errors"] for d in rep["drives"]] == ["0x00000000 (none)"] * 2
    assert all(d["firmware"] == "0.6" and d["axis_state"] == "CLOSED_LOOP_CONTROL" for d in rep["drives"])


def test_simulated_axis_answers_get_iq_and_get_torques_requests_decoded_by_cantools(tmp_path):
    import uuid

    from wmr_hil.bridges.can.odrive import proto as op
    from wmr_hil.bridges.can.settings import load_settings
    from wmr_hil.bridges.can.registry import make_sim
    from wmr_hil.control.params import InitialState, RobotParams
    from wmr_hil.seam.reference import ReferencePlantLink
    ch = f"iq-{uuid.uuid4().hex[:6]}"
    s = load_settings(link_config(tmp_path, "odrive", odrive={"firmware": "0.6"}), channel=ch)
    sim = make_sim(s, lambda: ReferencePlantLink(RobotParams(), InitialState())).start_thread()
    bus = can.Bus(interface="virtual", channel=ch)
    db = cantools.database.load_file(str(op.DBC["0.6"]))
    try:
        got = {}
        for cmd in (op.GET_IQ, op.GET_TORQUES):
            bus.send(can.Message(arbitration_id=op.frame_id(1, cmd), is_extended_id=False,
                                 is_remote_frame=True, dlc=8))
            while True:
                m = bus.recv(2.0)
                assert m is not None, f"no answer to the RTR of cmd 0x{cmd:03X}"
                if m.arbitration_id == op.frame_id(1, cmd) and not m.is_remote_frame:
                    got[cmd] = db.get_message_by_frame_id(cmd).decode(m.data)
                    break
        assert got[op.GET_IQ] == {"Iq_Setpoint": 0.0, "Iq_Measured": 0.0}
        assert got[op.GET_TORQUES] == {"Torque_Target": 0.0, "Torque_Estimate": 0.0}
    finally:
        bus.shutdown()
        sim.stop()


@pytest.mark.parametrize("clear", [False, True])
def test_drives_check_shows_an_odrive_error_latched_at_boot(tmp_path, clear):
    """Issue 20: the error is named before anything is cleared: refused (exit 1, the error
    by name), or with odrive.clear_errors reported in the axis's entry, then cleared."""
    cfg = link_config(tmp_path, "odrive", sim={"misbehave": {"left": "boot_error"}},
                      odrive={"clear_errors": clear})
    out = tmp_path / "check.json"
    code, stdout, err = run_cli("drives", "check", "--link-config", str(cfg), "--plant", "reference",
                                "--json", str(out))
    found = "odrive drive left (node 0): axis error 0x00000040 (MOTOR_FAILED) latched at bring-up"
    if not clear:
        assert code == 1 and found in err and "set odrive.clear_errors = true" in err
        return
    assert code == 0, err
    rep = json.loads(out.read_text())
    left, right = rep["drives"]
    assert left["at_bring_up"].startswith(found) and "Clear_Errors sent" in left["at_bring_up"]
    assert right["at_bring_up"] == "no error" and f"at_bring_up {found}" in stdout
