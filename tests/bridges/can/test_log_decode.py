"""Frames as published (issue 20): every frame of a recorded case-2 run of each profile
decodes strictly with the shipped DBCs written from the published tables (CiA 301/402,
ODrive CAN Simple per firmware, wmr.dbc, and the simulation-only sim_localisation.dbc):
0 undecodable, every DLC as the DBC says, 0 timestamps out of order. Counts per message
are printed."""

from __future__ import annotations

import uuid

import pytest

from wmr_hil.bridges.can.logdecode import decode_log, profile_dbcs
from wmr_hil.run.loop import run_lockstep, run_realtime
from wmr_hil.control.metrics import MetricsAccumulator

from drives_helpers import DT, make_link  # noqa: E402
from test_can_link import can_link, case2_like, controller  # noqa: E402

pytestmark = pytest.mark.can

CASES = [("cia402", "0.5"), ("odrive", "0.5"),
         pytest.param("odrive", "0.6", marks=pytest.mark.slow), pytest.param("wmr", None, marks=pytest.mark.slow)]


def _link(tmp_path, profile, fw, mode="lockstep"):
    log = tmp_path / f"{profile}.blf"
    if profile == "wmr":
        return can_link({"interface": "virtual", "channel": f"w-{uuid.uuid4().hex[:8]}"},
                        log_file=log, mode=mode), log
    sections = {"odrive": {"firmware": fw}} if profile == "odrive" else {}
    if mode == "wall":
        sections.setdefault(profile, {})["heartbeat_timeout_s"] = 1.0
    return make_link(tmp_path, profile, log_file=log, mode=mode, sections=sections), log


def _check(log, profile, fw):
    rep = decode_log(log, profile_dbcs(profile, fw or "0.5"),
                     odrive_nodes=(0, 1) if profile == "odrive" else ())
    print(profile, fw, rep["frames"], "frames;", rep["per_message"])
    assert rep["undecodable"] == []
    assert rep["backwards"] == []
    return rep


@pytest.mark.parametrize("profile, fw", CASES)
def test_every_frame_of_a_case2_run_decodes_strictly(tmp_path, profile, fw):
    link, log = _link(tmp_path, profile, fw)
    res = run_lockstep(link, controller(), case2_like(0.1), DT, 0.3,
                       MetricsAccumulator(0.1, 0.3, 0.1))
    assert res.completed
    rep = _check(log, profile, fw)
    per = rep["per_message"]
    # the cyclic exchange is all there, and the plant faults went out as frames
    torque = {"cia402": "RPDO1_1", "odrive": "Set_Input_Torque", "wmr": "TorqueCmd"}[profile]
    n = per.get(torque, 0)
    assert n >= res.ticks  # odrive: both axes under one message name (2 per tick)
    assert per.get("PlantFaultLoss", 0) >= 1 and per.get("PlantFaultMass", 0) >= 1


@pytest.mark.slow
@pytest.mark.parametrize("profile, fw", [("cia402", "0.5"), ("odrive", "0.6")])
def test_a_wall_clock_log_decodes_whole_with_monotonic_timestamps(tmp_path, profile, fw):
    """On the wall clock sender threads stamp frames before they queue them: the log still
    never goes backwards (a frame stamped early is logged at the latest time written)."""
    link, log = _link(tmp_path, profile, fw, mode="wall")
    res = run_realtime(link, controller(), case2_like(0.5), DT, 1.5,
                       MetricsAccumulator(0.2, 1.5, 0.5), handle_signals=False,
                       watchdog_timeout_s=1.0, max_plant_lag_s=1.0, max_missed_fraction=None)
    assert res.completed
    _check(log, profile, fw)


def test_the_decode_dbcs_are_the_profiles_own():
    from wmr_hil.bridges.can.odrive.proto import DBC
    assert profile_dbcs("odrive", "0.6", pose_from_can=False) == [DBC["0.6"]]
    assert all(p.is_file() for p in profile_dbcs("cia402") + profile_dbcs("odrive", "0.5"))
