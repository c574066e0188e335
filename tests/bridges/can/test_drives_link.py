"""The cia402 and odrive profiles end to end on the virtual bus: the real lockstep loop
against their simulated drives, frame-level checks decoded with canopen's and cantools' own
decoders, drives that misbehave, the fault layer, the pose sources."""

from __future__ import annotations

import math
import types
import uuid

import cantools
import canopen

import pytest

from wmr_hil.bridges.can.cia402.config import DEFAULT_EDS
from wmr_hil.bridges.can.odrive.proto import DBC as ODRIVE_DBC
from wmr_hil.bridges.can.settings import DEFAULT_DBC
from wmr_hil.exceptions import LinkInitializationError, LinkOperationError
from wmr_hil.seam.faults import FaultSpec
from wmr_hil.run.loop import run_lockstep
from wmr_hil.control.metrics import MetricsAccumulator
from wmr_hil.seam.reference import ReferencePlantLink

from drives_helpers import DT, INITIAL, PROFILES, ROBOT, Listener, make_link  # noqa: E402
from test_can_link import case2_like, controller  # noqa: E402

pytestmark = pytest.mark.can
WMR_DB = cantools.database.load_file(str(DEFAULT_DBC))


def run(link, duration_s=1.0, fault_s=0.5, faults=None, **kw):
    met = MetricsAccumulator(0.2, duration_s, fault_s)
    sched = case2_like(fault_s) if faults is None else faults
    return run_lockstep(link, controller(), sched, DT, duration_s, met, **kw)


def expect_stop(link, duration_s=1.0, **kw):
    with pytest.raises(LinkOperationError) as ei:
        run(link, duration_s, **kw)
    return ei.value, ei.value.result


def bus_of(link) -> dict[str, str]:
    return {"interface": link.settings.interface, "channel": link.settings.channel}


# -- equivalence, short (the full case 2 is in test_drives_case2.py) ---------------------------

@pytest.mark.parametrize("profile", PROFILES)
def test_short_lockstep_run_matches_the_reference_plant(tmp_path, profile):
    res = run(make_link(tmp_path, profile))
    ref = run(ReferencePlantLink(ROBOT, INITIAL, 1e-3))
    assert res.completed and res.ticks == 1000
    for k, v in ref.metrics.items():
        if isinstance(v, float) and v:
            # float32 on the wire (odrive); per-mille torque (cia402, 0.01 N m at the wheel)
            assert res.metrics[k] == pytest.approx(v, rel=2e-3 if profile == "cia402" else 1e-4), k


# -- frame level, decoded by canopen (CiA 402) and cantools (ODrive, pose) ---------------------

def test_cia402_frames_decode_with_canopen(tmp_path):
    link = make_link(tmp_path, "cia402")
    lis = Listener(bus_of(link))
    res = run(link, 0.2)
    frames = lis.drain()
    assert res.completed
    od = canopen.import_od(str(DEFAULT_EDS), node_id=1)
    node = canopen.Network().add_node(1, str(DEFAULT_EDS))  # a network never connected: decoding only
    node.tpdo.read(from_od=True)
    node.rpdo.read(from_od=True)
    by_id: dict[int, list] = {}
    for f in frames:
        by_id.setdefault(f.arbitration_id, []).append(f)
    # bring-up by SDO (expedited downloads to node 1): mode 10, 0x60C2 = 1 ms, 0x1017 = 50 ms
    writes = {}
    for f in by_id[0x601]:
        if f.data[0] & 0xE0 == 0x20:  # initiate download
            index, sub = f.data[1] | f.data[2] << 8, f.data[3]
            o = od[index] if sub == 0 and isinstance(od[index], canopen.objectdictionary.ODVariable) else od[index][sub]
            writes.setdefault((index, sub), []).append(o.decode_raw(bytes(f.data[4:4 + len(o) // 8])))
    assert writes[(0x6060, 0)] == [10]
    assert writes[(0x60C2, 1)] == [1] and writes[(0x60C2, 2)] == [-3]
    assert writes[(0x1017, 0)] == [50] and writes[(0x1006, 0)] == [1000]
    assert writes[(0x6040, 0)] == [0x06, 0x07, 0x0F]
    assert writes[(0x1A00, 1)] == [0x60410010] and writes[(0x1600, 2)] == [0x60710010]
    # NMT: reset node, then start, then pre-operational at the stop
    nmt = [(f.data[0], f.data[1]) for f in by_id[0x000]]
    assert nmt.index((0x81, 1)) < nmt.index((0x01, 1)) < nmt.index((0x80, 1))
    # cyclic: RPDO1 per SYNC, TPDO1 per SYNC, decoded by canopen's PDO maps
    syncs = by_id[0x080]
    assert len(syncs) >= 200 and all(len(f.data) == 0 for f in syncs)
    rp = node.rpdo[1]
    sent = []
    for f in by_id[0x201]:
        rp.on_message(0x201, f.data, f.timestamp)
        sent.append((rp["Controlword"].raw, rp["Target torque"].raw))
    assert all(cw == 0x0F for cw, _ in sent[:-2]) and sent[-1] == (0x06, 0)  # ... shutdown last
    assert sent[-2] == (0x0F, 0)  # zero torque before the shutdown
    assert any(abs(t) > 10 for _, t in sent)  # per mille: real torques went out
    tp = node.tpdo[1]
    states = []
    for f in by_id[0x181]:
        tp.on_message(0x181, f.data, f.timestamp)
        states.append(tp["Statusword"].raw & 0x6F)
        vel = tp["Velocity actual value"].raw
    assert len(states) >= 200 and all(s == 0x27 for s in states)
    assert vel != 0
    # heartbeats (0x700 + id, one byte: NMT state) and the pose, decoded by cantools
    assert {f.data[0] for f in by_id[0x701][1:]} >= {0x05}
    th = [WMR_DB.get_message_by_name("PoseTheta").decode(f.data)["pose_counter"] for f in by_id[0x283]]
    start = len(th) - 1 - th[::-1].index(0)  # the initial pose of this run (after the reset)
    assert th[start:start + 3] == [0, 1, 2]  # then one per SYNC


@pytest.mark.parametrize("fw", ("0.5", "0.6"))
def test_odrive_frames_decode_with_cantools(tmp_path, fw):
    link = make_link(tmp_path, "odrive", sections={"odrive": {"firmware": fw}})
    lis = Listener(bus_of(link))
    res = run(link, 0.2)
    frames = lis.drain()
    assert res.completed
    db = cantools.database.load_file(str(ODRIVE_DBC[fw]))
    seen = []
    for f in frames:
        node, cmd = f.arbitration_id >> 5, f.arbitration_id & 0x1F
        if node > 1 or f.is_remote_frame:
            continue
        msg = db.get_message_by_frame_id(cmd)
        seen.append((node, msg.name, msg.decode(f.data, decode_choices=True) if msg.length else {}))
    names = [(n, m) for n, m, _ in seen]
    for node in (0, 1):
        # issue 20: no error at bring-up, nothing cleared (Clear_Errors only with an error
        # reported and odrive.clear_errors = true: test_odrive_axis_error_at_boot_...)
        assert (node, "Clear_Errors") not in names
        i_mode = names.index((node, "Set_Controller_Mode"))
        assert seen[i_mode][2] == {"Control_Mode": "TORQUE_CONTROL", "Input_Mode": "PASSTHROUGH"}
        states = [d["Axis_Requested_State"] for n, m, d in seen if n == node and m == "Set_Axis_State"]
        assert states == ["CLOSED_LOOP_CONTROL", "IDLE"]
        torques = [d["Input_Torque"] for n, m, d in seen if n == node and m == "Set_Input_Torque"]
        assert len(torques) >= 200 and torques[-1] == 0.0 and any(abs(t) > 0.01 for t in torques)
        hb = [d for n, m, d in seen if n == node and m == "Heartbeat"]
        assert hb and hb[-2]["Axis_State"] in ("CLOSED_LOOP_CONTROL", "IDLE")
        est = [d for n, m, d in seen if n == node and m == "Get_Encoder_Estimates"]
        assert len(est) >= 200
    # the last torque to each axis is zero and precedes IDLE
    last_t = max(i for i, (n, m) in enumerate(names) if m == "Set_Input_Torque")
    last_idle = max(i for i, (n, m) in enumerate(names) if m == "Set_Axis_State")
    assert last_t < last_idle


# -- drives that misbehave -----------------------------------------------------------------------

@pytest.mark.parametrize("kind, match", [
    ("stays_disabled", r"cia402 drive left \(node 1\): did not reach READY TO SWITCH ON within 0.2 s "
                       r"after shutdown \(0x06\): state reached SWITCH ON DISABLED, statusword 0x0040"),
    ("fault", r"cia402 drive left \(node 1\): in FAULT at bring-up \(statusword 0x0008, error "
              r"register 0x03; EMCY 0x2310 \(continuous over-current; current, device output side\), "
              r"error register 0x03\); not reset: set cia402.fault_reset = true to send a fault reset "
              r"\(controlword bit 7 rising edge, 0x00 then 0x80\)$"),
    ("wrong_mode", r"cia402 drive left \(node 1\): 0x6061 shows mode 9, not 10"),
    ("no_heartbeat", r"no heartbeat after 0x1017 was written from cia402 drive left \(node 1\)"),
])
def test_cia402_bring_up_failures_name_drive_state_and_statusword(tmp_path, kind, match):
    link = make_link(tmp_path, "cia402", sections={"sim": {"misbehave": {"left": kind}},
                                                   "cia402": {"state_timeout_s": 0.2}})
    lis = Listener(bus_of(link))
    with pytest.raises(LinkInitializationError, match=match):
        run(link, 0.1)
    frames = lis.drain()  # no torque was ever commanded (the stop sends zero)
    assert all(f.data[2:4] == b"\x00\x00" for f in frames if f.arbitration_id in (0x201, 0x202))


def test_cia402_fault_reset_on_request_brings_a_faulted_drive_up(tmp_path):
    link = make_link(tmp_path, "cia402", sections={"sim": {"misbehave": {"right": "fault"}},
                                                   "cia402": {"fault_reset": True}})
    lis = Listener(bus_of(link))
    assert run(link, 0.05).completed
    cw = [f.data[4] | f.data[5] << 8 for f in lis.drain()
          if f.arbitration_id == 0x602 and f.data[0] & 0xE0 == 0x20 and f.data[1:3] == b"\x40\x60"]
    assert cw[:2] == [0x00, 0x80] and cw[2:] == [0x06, 0x07, 0x0F]
    # reported before it was reset, with the EMCY it booted with (the same text every run)
    assert link.profile.bringup_faults == [
        "cia402 drive right (node 2): in FAULT at bring-up (statusword 0x0008, error register 0x03; "
        "EMCY 0x2310 (continuous over-current; current, device output side), error register 0x03); "
        "fault reset sent (cia402.fault_reset = true)"]


@pytest.mark.parametrize("fault_reset", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_cia402_drive_booting_in_fault_gives_the_same_message_every_time(tmp_path, fault_reset):
    """The EMCY at boot is kept, not a stop (the race the issue saw: EMCY abort or the
    statusword refusal); three bring-ups, one message."""
    seen = set()
    for _ in range(3):
        link = make_link(tmp_path, "cia402", sections={"sim": {"misbehave": {"left": "fault"}},
                                                       "cia402": {"fault_reset": fault_reset,
                                                                  "state_timeout_s": 0.5}})
        try:
            link.start()
            seen.add(tuple(link.profile.bringup_faults))
        except LinkInitializationError as exc:
            seen.add(str(exc))
        finally:
            link.shutdown()
    assert len(seen) == 1
    (one,) = seen
    assert ("fault reset sent" in one[0]) if fault_reset else one.endswith("0x00 then 0x80)")


def test_cia402_fault_reset_takes_a_rising_edge_of_bit_7():
    """The simulated drive as CiA 402 says: bit 7 held high resets nothing; 0 then 1 does."""
    from wmr_hil.bridges.can.cia402 import objects as co
    from wmr_hil.bridges.can.cia402.sim import SimCia402Drive
    sent = []
    d = SimCia402Drive.__new__(SimCia402Drive)
    d.state, d.controlword, d.kind, d.id, d.error_register = co.FAULT, 0x80, None, 1, 3
    d.bench = types.SimpleNamespace(send=lambda i, data: sent.append((i, bytes(data))))
    d.on_controlword(0x80)  # level, no edge
    assert d.state == co.FAULT and sent == []
    d.on_controlword(0x00)
    d.on_controlword(0x80)  # the rising edge
    assert d.state == co.SWITCH_ON_DISABLED and d.error_register == 0
    assert sent == [(0x81, co.encode_emcy(0x0000, 0))]  # EMCY: error reset


def _last_rpdo_torques(frames, ids=(0x201, 0x202)):
    return {i: [f for f in frames if f.arbitration_id == i][-2].data[2:4] for i in ids}


def test_cia402_emcy_mid_run_is_a_safe_stop_naming_the_code(tmp_path):
    link = make_link(tmp_path, "cia402", sections={"sim": {"misbehave": {"right": "emcy@300"}}})
    lis = Listener(bus_of(link))
    exc, res = expect_stop(link)
    frames = lis.drain()
    assert "cia402 drive right (node 2): EMCY 0x2310 (continuous over-current; current, device output side), error register 0x03" in str(exc)
    # noticed in the answer to SYNC 300; stopped within two control periods
    assert 299 <= res.ticks <= 301, res.ticks
    assert _last_rpdo_torques(frames) == {0x201: b"\x00\x00", 0x202: b"\x00\x00"}


def test_cia402_heartbeat_that_stops_mid_run_is_a_safe_stop(tmp_path):
    link = make_link(tmp_path, "cia402", sections={"sim": {"misbehave": {"left": "heartbeat_stops@200"}}})
    lis = Listener(bus_of(link))
    exc, res = expect_stop(link, duration_s=30.0)
    frames = lis.drain()
    assert "cia402 drive left (node 1): no heartbeat for" in str(exc)
    assert "cia402.heartbeat_timeout_s = 0.25 s" in str(exc)
    assert res.ticks > 200 and not res.completed
    assert _last_rpdo_torques(frames) == {0x201: b"\x00\x00", 0x202: b"\x00\x00"}


def test_cia402_statusword_leaving_operation_enabled_is_a_safe_stop(tmp_path):
    link = make_link(tmp_path, "cia402")
    # the drive's own state machine: a controlword written by SDO-less means (a second
    # master) is simulated by faulting the simulated drive directly at tick 100
    drives = link._node

    def on_tick(k, t):
        if k == 100:
            drives.drives[0].state = "FAULT"
    exc, res = expect_stop(link, on_tick=on_tick)
    assert "cia402 drive left (node 1): statusword 0x0008 shows FAULT: the drive left OPERATION ENABLED" in str(exc)
    assert 100 <= res.ticks <= 102


@pytest.mark.parametrize("fw, bits", [("0.5", "0x00000040 (MOTOR_FAILED)"),
                                     pytest.param("0.6", "0x00000020 (DRV_FAULT)", marks=pytest.mark.slow)])
def test_odrive_axis_error_latched_at_boot_is_refused_by_name_and_nothing_cleared(tmp_path, fw, bits):
    link = make_link(tmp_path, "odrive", sections={"sim": {"misbehave": {"right": "boot_error"}},
                                                   "odrive": {"firmware": fw}})
    lis = Listener(bus_of(link))
    with pytest.raises(LinkInitializationError) as ei:
        run(link, 0.05)
    frames = lis.drain()
    assert str(ei.value) == (f"odrive drive right (node 1): axis error {bits} latched at bring-up "
                             f"(axis state IDLE); not cleared: set odrive.clear_errors = true to send "
                             f"Clear_Errors")
    sent = {f.arbitration_id for f in frames if not f.is_remote_frame}
    clear = {op_frame(n, "CLEAR_ERRORS") for n in (0, 1)}
    closed = {op_frame(n, "SET_AXIS_STATE") for n in (0, 1)}
    assert not sent & clear  # nothing cleared, nothing armed
    assert all(struct_u32(f.data) != 8 for f in frames if f.arbitration_id in closed)


def test_odrive_axis_error_at_boot_with_clear_errors_is_reported_then_cleared(tmp_path):
    link = make_link(tmp_path, "odrive", sections={"sim": {"misbehave": {"right": "boot_error"}},
                                                   "odrive": {"clear_errors": True}})
    lis = Listener(bus_of(link))
    assert run(link, 0.05).completed
    frames = lis.drain()
    assert link.profile.bringup_errors == [
        "odrive drive right (node 1): axis error 0x00000040 (MOTOR_FAILED) latched at bring-up "
        "(axis state IDLE); Clear_Errors sent (odrive.clear_errors = true)"]
    cleared = [f.arbitration_id for f in frames if f.arbitration_id in
               {op_frame(n, "CLEAR_ERRORS") for n in (0, 1)}]
    assert cleared == [op_frame(1, "CLEAR_ERRORS")]  # the axis with the error, once


def op_frame(node, cmd):
    from wmr_hil.bridges.can.odrive import proto as op
    return op.frame_id(node, getattr(op, cmd))


def struct_u32(data):
    return int.from_bytes(bytes(data[:4]), "little")


@pytest.mark.parametrize("fw, bits", [("0.5", "0x00000040 (MOTOR_FAILED)"), ("0.6", "0x00000020 (DRV_FAULT)")])
def test_odrive_axis_error_is_a_safe_stop_naming_the_bits(tmp_path, fw, bits):
    link = make_link(tmp_path, "odrive", sections={"sim": {"misbehave": {"left": "axis_error@250"}},
                                                   "odrive": {"firmware": fw}})
    lis = Listener(bus_of(link))
    exc, res = expect_stop(link)
    frames = lis.drain()
    assert f"odrive drive left (node 0): axis error {bits} in the heartbeat" in str(exc)
    assert 249 <= res.ticks <= 251, res.ticks  # noticed in the answer to the 250th pair
    last = [f for f in frames if f.arbitration_id in (0x0E, 0x2E)][-2:]
    assert [bytes(f.data) for f in last] == [bytes(8)] * 2  # 0.0 N m, DLC 8 as published


def test_odrive_heartbeat_that_stops_is_a_safe_stop(tmp_path):
    link = make_link(tmp_path, "odrive", sections={"sim": {"misbehave": {"right": "heartbeat_stops@100"}}})
    exc, res = expect_stop(link, duration_s=60.0)
    assert "odrive drive right (node 1): no heartbeat for" in str(exc) and not res.completed


@pytest.mark.parametrize("kind, match", [
    ("no_closed_loop", r"odrive drive left \(node 0\): did not reach CLOSED_LOOP_CONTROL \(heartbeat axis "
                       r"state IDLE, axis error 0x00000000: none\) within 0.3 s"),
    ("no_heartbeat", r"odrive: no heartbeat from odrive drive left \(node 0\) on virtual"),
])
def test_odrive_bring_up_failures(tmp_path, kind, match):
    with pytest.raises(LinkInitializationError, match=match):
        link = make_link(tmp_path, "odrive", sections={"sim": {"misbehave": {"left": kind}},
                                                       "odrive": {"state_timeout_s": 0.3}},
                         start_timeout_s=0.5)
        run(link, 0.1)


# -- the fault layer on the new profiles ---------------------------------------------------------

@pytest.mark.parametrize("profile", PROFILES)
def test_fault_layer_actuator_sensor_and_bus_faults(tmp_path, profile):
    faults = [FaultSpec("tau_left", "bias", 0.3, 1.0, value=0.5),
              FaultSpec("pose", "noise", 0.2, 1.0, value=1e-3, seed=3),
              FaultSpec("bus", "loss", 0.2, 1.0, probability=0.05, seed=4),
              FaultSpec("v_loss_frac", "plant", 0.5, 1.0, value=0.2)]
    res = run(make_link(tmp_path, profile), faults=faults)
    ref = run(ReferencePlantLink(ROBOT, INITIAL, 1e-3), faults=faults)
    clean = run(ReferencePlantLink(ROBOT, INITIAL, 1e-3), faults=[])
    assert res.completed
    st = res.extra["faults"]
    assert st.get("cmd_loss", 0) + st.get("meas_loss", 0) > 0
    # the faults acted (the run differs from a clean one) exactly as on the reference plant
    effect = abs(ref.metrics["rmse_position_m"] / clean.metrics["rmse_position_m"] - 1)
    assert effect > 5e-4
    assert abs(res.metrics["rmse_position_m"] / ref.metrics["rmse_position_m"] - 1) < 0.2 * effect


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("kind, what", [("error_frame", "CAN error frame received (protocol violation, bus error"),
                                        ("bus_off", "bus-off")])
def test_error_frames_and_bus_off_stop_the_run_at_zero_torque(tmp_path, profile, kind, what):
    link = make_link(tmp_path, profile)
    lis = Listener(bus_of(link))
    exc, res = expect_stop(link, faults=[FaultSpec("bus", kind, 0.3)])
    frames = lis.drain()
    assert what in str(exc) and "stopping the run" in str(exc)
    assert 300 <= res.ticks <= 302
    if kind == "error_frame":  # bus-off: the controller can no longer transmit at all
        tids = (0x201, 0x202) if profile == "cia402" else (0x0E, 0x2E)
        last = {i: [f for f in frames if f.arbitration_id == i][-1 if profile == "odrive" else -2] for i in tids}
        assert all(bytes(f.data)[-2 if profile == "cia402" else 0:] in (b"\x00\x00", bytes(8))
                   for f in last.values())


# -- pose sources ----------------------------------------------------------------------------------

@pytest.mark.parametrize("profile", PROFILES)
def test_odometry_pose_source_integrates_on_the_controller_side(tmp_path, profile):
    link = make_link(tmp_path, profile, sections={"pose": {"source": "odometry"}})
    assert link.describe()["pose_source"] == "odometry" and link.plant_channels == frozenset()
    faults = [FaultSpec("tau_right", "bias", 0.3, 1.0, value=0.4)]  # no plant channel needed
    res = run(link, faults=faults)
    ref = run(ReferencePlantLink(ROBOT, INITIAL, 1e-3), faults=faults)
    assert res.completed
    # fault-free plant: odometry (trapezoid over 1 ms) is the true pose to a few micrometres
    assert res.metrics["rmse_position_m"] == pytest.approx(ref.metrics["rmse_position_m"], rel=5e-3)


def test_odometry_cannot_serve_a_scenario_with_plant_faults(tmp_path):
    from wmr_hil.exceptions import UnsupportedChannelError
    link = make_link(tmp_path, "odrive", sections={"pose": {"source": "odometry"}})
    with pytest.raises(UnsupportedChannelError, match="v_loss_frac"):
        run(link, faults=[FaultSpec("v_loss_frac", "plant", 0.5, 1.0, value=0.2)])


# -- the simulated drives themselves ---------------------------------------------------------------

def test_simulated_cia402_drive_applies_torque_only_in_operation_enabled_cst():
    from wmr_hil.bridges.can.cia402 import objects as co
    from wmr_hil.bridges.can.settings import CAN_CONFIG_DIR, load_settings
    from wmr_hil.bridges.can.registry import make_sim
    s = load_settings(CAN_CONFIG_DIR / "cia402.toml", channel=f"sim-{uuid.uuid4().hex[:6]}", plant="reference")
    sim = make_sim(s, lambda: ReferencePlantLink(ROBOT, INITIAL, 1e-3))
    try:
        d = sim.drives[1]  # the right drive: direction -1, gear 10
        d.nmt, d.mode, d.target = 0x05, co.MODE_CST, 500  # 500 per mille of 1 N m at the motor
        for state in (co.SWITCH_ON_DISABLED, co.READY_TO_SWITCH_ON, co.SWITCHED_ON, co.QUICK_STOP_ACTIVE, co.FAULT):
            d.state = state
            assert d.wheel_torque() == 0.0 and d.applied_permille == 0, state
        d.state = co.OPERATION_ENABLED
        assert d.wheel_torque() == pytest.approx(-10 * 0.5) and d.applied_permille == 500
        d.target = 5000  # clamped to 0x6072 = 2000 per mille
        assert d.wheel_torque() == pytest.approx(-10 * 2.0)
        d.mode = 9  # not CST: no torque
        assert d.wheel_torque() == 0.0
    finally:
        sim.stop()


class _FailingPlant(ReferencePlantLink):
    """A plant whose step fails at its 150th call (an FMU error, say)."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.n = 0

    def exchange(self, tl, tr, dt):
        self.n += 1
        if self.n == 150:
            raise RuntimeError("fmi2DoStep returned fmi2Error")
        return super().exchange(tl, tr, dt)


@pytest.mark.parametrize("profile, match", [
    ("cia402", "cia402 drive left (node 1): EMCY 0xFF00 (device specific)"),
    ("odrive", "odrive drive left (node 0): axis error")])
def test_a_plant_error_in_the_simulated_drives_is_a_safe_stop(tmp_path, profile, match):
    """The simulated side as an external node on the bus, serving a plant that fails."""
    from wmr_hil.bridges.can.settings import load_settings
    from wmr_hil.bridges.can.registry import make_sim
    from drives_helpers import link_config
    cfg = link_config(tmp_path, profile, link={"node": "external"})
    ch = f"ext-{uuid.uuid4().hex[:6]}"
    sim = make_sim(load_settings(cfg, channel=ch), lambda: _FailingPlant(ROBOT, INITIAL, 1e-3)).start_thread()
    try:
        from wmr_hil.bridges.can import CanLink
        link = CanLink(ROBOT, INITIAL, DT, link_config=cfg, channel=ch)
        exc, res = expect_stop(link)
        assert match in str(exc)
        assert 148 <= res.ticks <= 151
    finally:
        sim.stop()


@pytest.mark.slow
@pytest.mark.parametrize("fw", ["0.5", "0.6"])
def test_odrive_lockstep_axis_error_stops_at_the_same_tick_every_run(tmp_path, fw):
    """Issue 20: the same simulated axis error (after plant step 1000) in lockstep stops the
    run at one tick, run after run (the error goes out in a heartbeat sent at once, ahead of
    that step's estimates; never with the axes' periodic heartbeat timer)."""
    ticks = set()
    for i in range(3):
        (tmp_path / str(i)).mkdir()
        link = make_link(tmp_path / str(i), "odrive", sections={
            "sim": {"misbehave": {"left": "axis_error@1000"}}, "odrive": {"firmware": fw}})
        exc, res = expect_stop(link, duration_s=1.2)
        assert "axis error" in str(exc)
        ticks.add(res.ticks)
    assert ticks == {999}  # the 1000th step answers tick 999's torques
