"""The real-drive profiles' pure parts: the EDS (through canopen), the ODrive DBCs (through
cantools) against the profile's own codecs, the 402 state machine, EMCY, units, link-config
validation, bus load, odometry. No bus."""

from __future__ import annotations

import math
import struct

import cantools
import canopen
import pytest

from wmr_hil.bridges.can.cia402 import objects as co
from wmr_hil.bridges.can.odrive import proto as op
from wmr_hil.bridges.can.busload import profile_load
from wmr_hil.bridges.can.cia402.config import DEFAULT_EDS
from wmr_hil.bridges.can.pose import Odometry, decode_pose_theta, decode_pose_xy, encode_pose
from wmr_hil.bridges.can.cia402.profile import decode_tpdo1, encode_rpdo1
from wmr_hil.bridges.can.settings import CAN_CONFIG_DIR, load_settings
from wmr_hil.exceptions import ConfigError

pytestmark = pytest.mark.can


# -- the EDS ------------------------------------------------------------------------------------

REQUIRED = (0x1000, 0x1005, 0x1006, 0x1014, 0x1017, 0x1400, 0x1600, 0x1800, 0x1A00, 0x6040,
            0x6041, 0x6060, 0x6061, 0x6071, 0x6072, 0x6076, 0x6077, 0x606C, 0x6064, 0x60C2, 0x6502)


def test_eds_has_every_object_the_issue_names_with_cia_types():
    od = canopen.import_od(str(DEFAULT_EDS), node_id=7)
    for i in REQUIRED:
        assert i in od, f"0x{i:04X} missing"
    t = canopen.objectdictionary
    assert od[0x6040].data_type == t.UNSIGNED16 and od[0x6041].data_type == t.UNSIGNED16
    assert od[0x6071].data_type == t.INTEGER16 and od[0x6077].data_type == t.INTEGER16
    assert od[0x6072].data_type == t.UNSIGNED16 and od[0x6076].data_type == t.UNSIGNED32
    assert od[0x606C].data_type == t.INTEGER32 and od[0x6064].data_type == t.INTEGER32
    assert od[0x6060].data_type == t.INTEGER8 and od[0x6061].data_type == t.INTEGER8
    assert od[0x60C2][1].data_type == t.UNSIGNED8 and od[0x60C2][2].data_type == t.INTEGER8
    assert od[0x1017].data_type == t.UNSIGNED16
    # $NODEID arithmetic: EMCY 0x80 + id, RPDO1 0x200 + id, TPDO1 0x180 + id
    assert od[0x1014].default == 0x87 and od[0x1400][1].default == 0x207 and od[0x1800][1].default == 0x187
    assert od[0x1000].default & 0xFFFF == co.PROFILE_402
    assert od[0x6502].default & co.SUPPORTED_CST_BIT
    # the default mappings decode to the profile's own TPDO1 / RPDO1 layouts
    tp = [co.split_entry(od[0x1A00][k].default) for k in range(1, od[0x1A00][0].default + 1)]
    assert tp == [(0x6041, 0, 16), (0x606C, 0, 32), (0x6077, 0, 16)]
    rp = [co.split_entry(od[0x1600][k].default) for k in range(1, od[0x1600][0].default + 1)]
    assert rp == [(0x6040, 0, 16), (0x6071, 0, 16)]


# -- the 402 state machine, EMCY, units ---------------------------------------------------------

@pytest.mark.parametrize("sw, state", [
    (0x0000, co.NOT_READY), (0x0040, co.SWITCH_ON_DISABLED), (0x0250, co.SWITCH_ON_DISABLED),
    (0x0021, co.READY_TO_SWITCH_ON), (0x0023, co.SWITCHED_ON), (0x0027, co.OPERATION_ENABLED),
    (0x0237, co.OPERATION_ENABLED), (0x0007, co.QUICK_STOP_ACTIVE), (0x000F, co.FAULT_REACTION_ACTIVE),
    (0x0008, co.FAULT), (0x0218, co.FAULT)])
def test_statusword_decoding(sw, state):
    assert co.state_of(sw) == state


def test_statusword_without_a_state_is_a_value_error():
    with pytest.raises(ValueError, match="0x0061"):
        co.state_of(0x0061)


def test_state_machine_walk_and_fault_reset():
    s = co.SWITCH_ON_DISABLED
    for cw, want in ((0x06, co.READY_TO_SWITCH_ON), (0x07, co.SWITCHED_ON), (0x0F, co.OPERATION_ENABLED),
                     (0x07, co.SWITCHED_ON), (0x0F, co.OPERATION_ENABLED), (0x02, co.QUICK_STOP_ACTIVE),
                     (0x00, co.SWITCH_ON_DISABLED)):
        s = co.next_state(s, cw)
        assert s == want, (hex(cw), s)
    assert co.next_state(co.FAULT, 0x0F) == co.FAULT
    assert co.next_state(co.FAULT, 0x80) == co.SWITCH_ON_DISABLED
    assert co.next_state(co.SWITCH_ON_DISABLED, 0x0F) == co.SWITCH_ON_DISABLED  # no skipping


def test_emcy_decoding_and_meaning():
    data = co.encode_emcy(0x2310, 0x03, b"\x01\x02")
    assert len(data) == 8
    assert co.decode_emcy(data) == (0x2310, 0x03, b"\x01\x02\x00\x00\x00")
    assert co.emcy_meaning(0x2310) == "continuous over-current; current, device output side"
    assert co.emcy_meaning(0x2311) == "current, device output side"  # a class only
    assert co.emcy_meaning(0x7300) == "sensor" and co.emcy_meaning(0x7000) == "additional modules"
    assert co.emcy_meaning(0x8130) == "life guard or heartbeat error"
    assert co.emcy_meaning(0x4210) == "excess temperature, device; device temperature"
    with pytest.raises(ValueError, match="8 bytes"):
        co.decode_emcy(b"\x00\x10")


def test_interpolation_period_and_torque_quantisation():
    assert co.interpolation_period(1e-3) == (1, -3)
    assert co.interpolation_period(2.5e-3) == (25, -4)
    assert co.interpolation_period(0.1) == (1, -1)
    with pytest.raises(ValueError, match="dt_s"):
        co.interpolation_period(1e-7 * 3.3)
    # per mille of the rated torque (1000 mN m), rounded, clamped to 0x6072
    assert co.torque_to_permille(0.1234, 1000, 2000) == 123
    assert co.torque_to_permille(-0.1236, 1000, 2000) == -124
    assert co.torque_to_permille(5.0, 1000, 2000) == 2000
    assert co.torque_to_permille(-5.0, 1000, 1500) == -1500
    assert co.torque_to_permille(float("nan"), 1000, 2000) == 0
    assert co.permille_to_torque(123, 1000) == pytest.approx(0.123)


def test_pdo_codecs_match_canopen_mapping_and_types():
    fmt = co.pdo_format([(16, False), (32, True), (16, True)])
    assert fmt.size == 8
    data = fmt.pack(0x0027, -123456, -42)
    assert decode_tpdo1(data) == (0x0027, -123456, -42)
    assert encode_rpdo1(0x000F, -7) == struct.pack("<Hh", 0x000F, -7)
    with pytest.raises(ValueError):
        decode_tpdo1(data[:7])


# -- ODrive: the DBCs against the profile's codecs ----------------------------------------------

@pytest.mark.parametrize("fw", op.FIRMWARES)
def test_odrive_dbc_matches_the_codecs(fw):
    db = cantools.database.load_file(str(op.DBC[fw]))
    ids = {m.name: m.frame_id for m in db.messages}
    assert ids["Heartbeat"] == op.HEARTBEAT and ids["Estop"] == op.ESTOP
    assert ids["Set_Axis_State"] == op.SET_AXIS_STATE and ids["Get_Encoder_Estimates"] == op.GET_ENCODER_ESTIMATES
    assert ids["Set_Controller_Mode"] == op.SET_CONTROLLER_MODE and ids["Set_Input_Torque"] == op.SET_INPUT_TORQUE
    assert ids["Set_Limits"] == op.SET_LIMITS and ids["Get_Iq"] == op.GET_IQ and ids["Clear_Errors"] == op.CLEAR_ERRORS
    assert ("Get_Error" in ids and "Get_Torques" in ids) == (fw == "0.6")
    if fw == "0.6":
        assert ids["Get_Error"] == op.GET_ERROR and ids["Get_Torques"] == op.GET_TORQUES
    hb = db.get_message_by_name("Heartbeat")
    d = hb.decode(op.encode_heartbeat(0x40 | 0x1, 8, fw), decode_choices=False)
    assert d["Axis_Error"] == 0x41 and d["Axis_State"] == 8
    if fw == "0.5":
        assert d["Motor_Error_Flag"] == 1 and d["Encoder_Error_Flag"] == 0
    data = hb.encode({s.name: 0 for s in hb.signals} | {"Axis_Error": 0x2000000, "Axis_State": 1})
    assert op.decode_heartbeat(data, fw) == (0x2000000, 1)
    enc = db.get_message_by_name("Get_Encoder_Estimates")
    d = enc.decode(op.encode_encoder_estimates(1.5, -2.25))
    assert d == {"Pos_Estimate": 1.5, "Vel_Estimate": -2.25}
    assert op.decode_encoder_estimates(enc.encode({"Pos_Estimate": 3.0, "Vel_Estimate": 0.5})) == (3.0, 0.5)
    tq = db.get_message_by_name("Set_Input_Torque")
    assert tq.decode(op.encode_torque(0.75))["Input_Torque"] == 0.75
    mode = db.get_message_by_name("Set_Controller_Mode")
    assert mode.decode(op.encode_controller_mode(op.CONTROL_TORQUE, op.INPUT_PASSTHROUGH),
                       decode_choices=True) == {"Control_Mode": "TORQUE_CONTROL", "Input_Mode": "PASSTHROUGH"}
    assert db.get_message_by_name("Set_Axis_State").decode(op.encode_u32(8), decode_choices=True) \
        == {"Axis_Requested_State": "CLOSED_LOOP_CONTROL"}
    assert db.get_message_by_name("Clear_Errors").length == len(op.clear_errors_payload(fw))


def test_odrive_ids_and_error_names():
    assert op.frame_id(1, op.SET_INPUT_TORQUE) == 0x2E and op.split_id(0x2E) == (1, 0x0E)
    assert op.frame_id(0x3F, 0x1F) == 0x7FF
    assert op.error_names(0x40 | 0x4000, "0.5") == "MOTOR_FAILED, ESTOP_REQUESTED"
    assert op.error_names(0x20 | 0x80000000, "0.6") == "DRV_FAULT, 0x80000000"
    assert op.error_names(0, "0.6") == "none"
    with pytest.raises(ValueError):
        op.decode_encoder_estimates(struct.pack("<ff", float("nan"), 0.0))


# -- pose, odometry -------------------------------------------------------------------------------

def test_pose_frames_round_trip_and_reject_garbage():
    xy, th = encode_pose(1.25, -2.5, 3.0, 300)
    assert decode_pose_xy(xy) == (1.25, -2.5) and decode_pose_theta(th) == (3.0, 300 & 0xFF)
    with pytest.raises(ValueError):
        decode_pose_xy(struct.pack("<ff", float("nan"), 0.0))
    with pytest.raises(ValueError):
        decode_pose_theta(th[:4])


def test_odometry_is_exact_on_a_circle_and_a_line():
    v, w, dt = 1.0, 0.5, 1e-3
    o = Odometry(0.0, 0.0, 0.0, v, w)
    for _ in range(4000):
        x, y, th = o.update(v, w, dt)
    R = v / w  # a circle of radius v / w from the origin, heading 0
    assert th == pytest.approx(2.0, abs=1e-12)
    assert x == pytest.approx(R * math.sin(th), abs=1e-9) and y == pytest.approx(R * (1 - math.cos(th)), abs=1e-9)
    o = Odometry(0.0, 0.0, 0.0, 0.0, 0.0)  # constant acceleration on a line: trapezoid is exact
    for k in range(1, 1001):
        x, _, _ = o.update(2.0 * k * dt, 0.0, dt)
    assert x == pytest.approx(0.5 * 2.0 * 1.0 ** 2, abs=1e-12)


# -- link configs ---------------------------------------------------------------------------------

@pytest.mark.parametrize("name, profile", [("cia402.toml", "cia402"), ("odrive.toml", "odrive")])
def test_shipped_link_configs_load(name, profile):
    s = load_settings(CAN_CONFIG_DIR / name)
    assert s.profile == profile and s.profile_config.pose.source == "can"
    w = s.profile_config.wheels
    assert w["left"].direction == 1 and w["right"].direction == -1 and w["left"].gear_ratio == 10.0


def test_bad_cia402_config_reports_every_problem_naming_the_field(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[link]\nprofile = "cia402"\n[wheels.left]\nnode_id = 200\ndirection = 2\n'
                 '[wheels.right]\nnode_id = 3\ngear_ratio = -1\n[pose]\nsource = "gps"\nlocalisation_node_id = 3\n'
                 '[cia402]\neds = "nope.eds"\nvelocity_unit = "deg/s"\nheartbeat_period_ms = 100\n'
                 'heartbeat_timeout_s = 0.05\nbogus = 1\nfault_reset = 1\n', encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_settings(f)
    msg = str(ei.value)
    for want in ("wheels.left.node_id: must be a node id 1..127, got 200",
                 "wheels.left.direction: must be 1 or -1, got 2",
                 "wheels.right.gear_ratio: must be > 0 (motor turns per wheel turn), got -1.0",
                 "pose.source: must be one of can, odometry, got 'gps'",
                 "cia402.eds: no such EDS file", "cia402.velocity_unit: must be one of rpm, inc/s",
                 "cia402.heartbeat_timeout_s: must be longer than cia402.heartbeat_period_ms (100 ms)",
                 "cia402.bogus: unknown key", "cia402.fault_reset: expected true or false, got 1"):
        assert want in msg, (want, msg)


def test_bad_odrive_config_and_unknown_profile(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[link]\nprofile = "odrive"\n[wheels.left]\nnode_id = 64\n[odrive]\nfirmware = "0.4"\n'
                 '[pose]\nlocalisation_node_id = 12\n', encoding="utf-8")
    with pytest.raises(ConfigError) as ei:
        load_settings(f)
    msg = str(ei.value)
    assert "wheels.left.node_id: must be a node id 0..63, got 64" in msg
    assert "odrive.firmware: must be one of 0.5, 0.6, got '0.4'" in msg
    g = tmp_path / "unknown.toml"
    g.write_text('[link]\nprofile = "epos"\n', encoding="utf-8")
    with pytest.raises(ConfigError, match="link.profile: must be one of wmr, cia402, odrive, got 'epos'"):
        load_settings(g)


# -- bus load ---------------------------------------------------------------------------------------

def test_bus_load_of_the_profiles_hand_checked():
    # cia402: RPDO1 x2 (4 B: 95 bit), SYNC (0 B: 55), TPDO1 x2 (8 B: 135), PoseXY (135), PoseTheta (105)
    sched = {"per_tick": [("RPDO1 left", 4), ("RPDO1 right", 4), ("SYNC", 0), ("TPDO1 left", 8),
                          ("TPDO1 right", 8), ("PoseXY", 8), ("PoseTheta", 5)],
             "periodic": [("Heartbeat left", 1, 50.0), ("Heartbeat right", 1, 50.0)]}
    d = profile_load(sched, 1000.0, 1_000_000)
    assert d["bits_per_tick"] == 2 * 95 + 55 + 2 * 135 + 135 + 105 == 755
    assert d["bits_per_s"] == 755_000 + 2 * 65 * 50
    assert d["status"] == "warn"
    assert profile_load(sched, 1000.0, 500_000)["status"] == "refuse"
