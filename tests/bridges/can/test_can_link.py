"""The CAN link end to end: the real lockstep loop over a bus, bad frames, bus failures,
the safe stop, and the frame log. Parametrised over interfaces: ``virtual`` always,
``socketcan`` on ``vcan0`` where it exists (run inside ../shared/tools/vcan-uml/run)."""

from __future__ import annotations

import math
import struct
import threading
import time
import uuid

import can
from can.interfaces.virtual import VirtualBus
import cantools
import pytest

from wmr_hil.bridges.can import DEFAULT_DBC, CanDriveNode, CanLink, make_plant_factory
from wmr_hil.control.controllers import Controller, ControllerSpec
from wmr_hil.exceptions import (
    LinkInitializationError,
    LinkOperationError,
    LinkTimeoutError,
    RunStopped,
    UnsupportedChannelError,
)
from wmr_hil.run.loop import run_lockstep
from wmr_hil.control.metrics import MetricsAccumulator
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlantLink
from wmr_hil.seam.schedule import Schedule
from wmr_hil.seam.schedule import ScheduledChannel as SC
from wmr_hil.control.trajectories import Circle

pytestmark = pytest.mark.can

ROBOT, INITIAL, DT = RobotParams(), InitialState(), 1e-3
DB = cantools.database.load_file(str(DEFAULT_DBC))


def _socketcan_missing() -> str | None:
    try:
        bus = can.Bus(interface="socketcan", channel="vcan0")
    except Exception as exc:  # no AF_CAN in this kernel, or no vcan0
        return (f"no SocketCAN vcan0 here ({type(exc).__name__}: {exc}); "
                f"run inside ../shared/tools/vcan-uml/run")
    bus.shutdown()
    return None


IFACES = [pytest.param("virtual", id="virtual"),
          pytest.param("socketcan", id="socketcan", marks=pytest.mark.socketcan)]


@pytest.fixture(params=IFACES)
def bus_cfg(request) -> dict[str, str]:
    if request.param == "socketcan":
        reason = _socketcan_missing()
        if reason:
            pytest.skip(reason)
        return {"interface": "socketcan", "channel": "vcan0"}
    return {"interface": "virtual", "channel": f"wmr-test-{uuid.uuid4().hex[:8]}"}


def controller() -> Controller:
    g = dict(kp_v=150, ki_v=0.01, kd_v=0.001, kp_omega=50, ki_omega=0.1, kd_omega=0.001)
    spec = ControllerSpec("ftc", True, True, 5, 5, 0.2, g, v_max_mps=3, omega_max_radps=3)
    return Controller(spec, Circle(), DT)


def case2_like(fault_s: float = 3.0) -> Schedule:
    return Schedule([
        SC("v_loss_frac", "sinusoid", start_s=fault_s, amplitude=0.25, omega_radps=1.0),
        SC("omega_loss_frac", "step", start_s=fault_s, value=0.3),
        SC("delta_mass_kg", "sinusoid", amplitude=3.0, omega_radps=0.5),
        SC("delta_inertia_kgm2", "sinusoid", amplitude=0.5, omega_radps=0.5),
    ])


def run(link, duration_s: float = 10.0, fault_s: float = 3.0, **kw):
    met = MetricsAccumulator(1.0, duration_s, fault_s)
    return run_lockstep(link, controller(), case2_like(fault_s), DT, duration_s, met, **kw)


def can_link(bus_cfg, **kw) -> CanLink:
    kw.setdefault("plant", "reference")
    return CanLink(ROBOT, INITIAL, DT, **bus_cfg, **kw)


class Listener:
    """A third bus object on the same channel recording the command frames, read by its own
    thread so that a kernel socket buffer (SocketCAN) never overflows."""

    NAMES = ("TorqueCmd", "NodeCommand", "HeartbeatDrive")

    def __init__(self, bus_cfg):
        ids = [DB.get_message_by_name(n).frame_id for n in self.NAMES]
        self.bus = can.Bus(**bus_cfg, can_filters=[
            {"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ids])
        self.frames: list[can.Message] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self):
        while not self._stop.is_set():
            m = self.bus.recv(0.05)
            if m is not None:
                self.frames.append(m)

    def drain(self) -> list[can.Message]:
        """Everything seen, once the bus has been quiet for 0.2 s (bounded: 10 s)."""
        end = time.monotonic() + 10.0
        n = -1
        while n != len(self.frames) and time.monotonic() < end:
            n = len(self.frames)
            self._stop.wait(0.2)
        self._stop.set()
        self._thread.join(5.0)
        self.bus.shutdown()
        return list(self.frames)


def last_torque(frames: list[can.Message]) -> dict[str, float]:
    tid = DB.get_message_by_name("TorqueCmd").frame_id
    cmds = [f for f in frames if f.arbitration_id == tid and not f.is_error_frame]
    assert cmds, "no TorqueCmd seen"
    return DB.decode_message(tid, cmds[-1].data)


# tolerance of the CAN run against the reference plant (float32 on the wire; documented
# in docs/can.md): tracking metrics to 1e-5 relative, observer estimation errors to 1e-5
# absolute, detection at the same tick.
REL_TRACKING, ABS_OBSERVER = 1e-5, 1e-5

# 10 s on virtual; a shorter run on vcan0 in the user-mode VM (slow system calls)
#: the fault is at 3 s: 4 s hold it and a second of the reaction, on either bus
DURATION = {"virtual": 4.0, "socketcan": 4.0}


def test_lockstep_case2_like_matches_reference_plant(bus_cfg):
    dur = DURATION[bus_cfg["interface"]]
    ref = run(ReferencePlantLink(ROBOT, INITIAL), dur)
    link = can_link(bus_cfg)
    res = run(link, dur)
    assert res.completed and res.ticks == int(round(dur / DT))
    for k, v in ref.metrics.items():
        assert res.metrics[k] == pytest.approx(v, rel=REL_TRACKING, abs=1e-12), k
    for k, v in ref.observer.items():
        if isinstance(v, float) and k.startswith("rmse"):  # estimate errors: tiny, absolute
            assert abs(res.observer[k] - v) <= ABS_OBSERVER, k
        elif isinstance(v, float) and k.startswith("rms"):
            assert res.observer[k] == pytest.approx(v, rel=REL_TRACKING), k
        else:  # onset, detection time and delay: the same tick
            assert res.observer[k] == v, k
    st = link.stats()
    assert st["measurements"] == res.ticks + 1
    assert st["lost"] == st["bad_payload"] == st["bad_length"] == st["unknown_id"] == 0
    assert st["error_frames"] == st["timeouts"] == st["stale"] == 0
    assert st["node"]["steps"] == res.ticks


def test_lockstep_is_deterministic():
    cfg = {"interface": "virtual", "channel": f"wmr-det-{uuid.uuid4().hex[:6]}"}
    a = run(can_link(cfg), 2.0, 1.0)
    b = run(can_link(cfg), 2.0, 1.0)
    assert a.metrics == b.metrics and a.observer == b.observer


def test_plant_fault_frames_reach_the_plant(bus_cfg):
    link = can_link(bus_cfg)
    try:
        node_plant = link._node.plant
        link.start()
        link.set_plant_input("v_loss_frac", 0.25)
        link.set_plant_input("delta_mass_kg", 1.5)
        link.exchange(1.0, 1.0, DT)
        assert (node_plant.plant.kv, node_plant.plant.dm) == (0.25, 1.5)
        link.set_plant_input("omega_loss_frac", 0.125)
        link.exchange(1.0, 1.0, DT)
        assert node_plant.plant.kw == 0.125
    finally:
        link.shutdown()


def test_bad_frames_are_counted_and_ignored(bus_cfg):
    clean = run(can_link(bus_cfg), 1.0, 0.5)
    inj = can.Bus(**bus_cfg)
    fb = DB.get_message_by_name("WheelFbLeft").frame_id
    pose = DB.get_message_by_name("PoseXY").frame_id
    theta = DB.get_message_by_name("PoseTheta").frame_id
    hb = DB.get_message_by_name("HeartbeatDrive").frame_id
    torque = DB.get_message_by_name("TorqueCmd").frame_id
    nan = struct.pack("<f", math.nan)
    rounds = range(100, 105)

    def inject(k, _t):
        if k in rounds:
            for msg in (
                can.Message(arbitration_id=0x7FF, data=b"\x01\x02", is_extended_id=False),   # unknown
                can.Message(arbitration_id=fb, data=b"\x00" * 7, is_extended_id=True),       # 29-bit
                can.Message(arbitration_id=fb, data=b"\x00\x00\x80", is_extended_id=False),  # DLC 3
                can.Message(arbitration_id=hb, data=b"\x05", is_extended_id=False),          # DLC 1
                can.Message(arbitration_id=pose, data=nan * 2, is_extended_id=False),        # NaN
                can.Message(arbitration_id=theta, data=struct.pack("<fB", 1e7, 0),          # out of range
                            is_extended_id=False),
                can.Message(arbitration_id=torque, data=b"\xff" * 8, is_extended_id=False),  # NaN torque
                can.Message(arbitration_id=torque, data=b"\x00", is_extended_id=False),      # short torque
            ):
                inj.send(msg)

    link = can_link(bus_cfg)
    try:
        res = run(link, 1.0, 0.5, on_tick=inject)
    finally:
        inj.shutdown()
    assert res.completed
    # nothing injected reached the controller or the plant: the same run as without
    assert res.metrics == clean.metrics and res.observer == clean.observer
    st = link.stats()
    n = len(rounds)
    assert (st["unknown_id"], st["bad_length"], st["bad_payload"]) == (2 * n, 2 * n, 2 * n)
    assert st["unexpected"] == 2 * n  # TorqueCmd from someone else: not ours to decode
    node = st["node"]
    assert node["bad_payload"] == n and node["bad_length"] == n


# error classes of linux/can/error.h (an error frame without a class bit never reaches a
# SocketCAN socket: the kernel matches error frames against the class mask)
@pytest.mark.parametrize("error_id, what", [(0x080, "bus error"), (0x040, "bus-off")])
def test_error_frame_stops_the_run_safely(bus_cfg, error_id, what):
    lis = Listener(bus_cfg)
    inj = can.Bus(**bus_cfg)

    def inject(k, _t):
        if k == 50:
            inj.send(can.Message(arbitration_id=error_id, is_error_frame=True, dlc=8,
                                 data=bytes(8)))

    link = can_link(bus_cfg)
    try:
        with pytest.raises(LinkOperationError, match=f"CAN error frame received \\({what}.*stopping the run"):
            run(link, 1.0, 0.5, on_tick=inject)
    finally:
        inj.shutdown()
    assert link.stats()["error_frames"] == 1
    assert last_torque(lis.drain()) == {"tau_left_nm": 0.0, "tau_right_nm": 0.0}


class _FlakyVirtualBus(VirtualBus):
    """A virtual bus whose state a test can set (the virtual interface has none)."""

    _state = can.BusState.ACTIVE

    @property
    def state(self):
        return self._state

    @state.setter
    def state(self, value):
        self._state = value


def test_bus_off_state_stops_the_run_safely():
    cfg = {"interface": "virtual", "channel": f"wmr-busoff-{uuid.uuid4().hex[:6]}"}
    lis = Listener(cfg)
    bus = _FlakyVirtualBus(channel=cfg["channel"])
    link = can_link(cfg, bus=bus, state_check_every=10)

    def fail(k, _t):
        if k == 200:
            bus.state = can.BusState.ERROR

    try:
        with pytest.raises(LinkOperationError, match="bus state ERROR \\(bus-off\\); stopping the run"):
            run(link, 1.0, 0.5, on_tick=fail)
    finally:
        bus.shutdown()
    assert last_torque(lis.drain()) == {"tau_left_nm": 0.0, "tau_right_nm": 0.0}


def test_drive_that_stops_answering_times_out(bus_cfg):
    lis = Listener(bus_cfg)
    link = can_link(bus_cfg, response_timeout_s=0.3)

    def kill(k, _t):
        if k == 100:
            link._node.stop()  # the drive dies: no feedback, no heartbeat

    with pytest.raises(LinkTimeoutError, match="no feedback for SYNC 101 from drive node 1"):
        run(link, 1.0, 0.5, on_tick=kill)
    assert link.stats()["timeouts"] == 1
    assert last_torque(lis.drain()) == {"tau_left_nm": 0.0, "tau_right_nm": 0.0}


def test_zero_torque_is_the_last_command_after_a_stop(bus_cfg):
    lis = Listener(bus_cfg)

    def stop(k, _t):
        if k == 300:
            raise RunStopped("test stop")

    link = can_link(bus_cfg)
    with pytest.raises(RunStopped, match="test stop") as ei:
        run(link, 1.0, 0.5, on_tick=stop)
    res = getattr(ei.value, "result", None)
    assert res is None or not res.completed
    frames = lis.drain()
    assert last_torque(frames) == {"tau_left_nm": 0.0, "tau_right_nm": 0.0}
    # and the node was told to stop after it
    names = [DB.get_message_by_frame_id(f.arbitration_id).name for f in frames
             if f.arbitration_id in {m.frame_id for m in DB.messages}]
    assert names[-1] in ("NodeCommand", "HeartbeatDrive")
    link.shutdown()  # twice is fine


def test_plant_channels_come_from_the_node(bus_cfg):
    class OnlySpeedLoss(ReferencePlantLink):
        plant_channels = frozenset({"v_loss_frac"})

    node = CanDriveNode(lambda: OnlySpeedLoss(ROBOT, INITIAL), **bus_cfg).start_thread()
    try:
        link = can_link(bus_cfg, node="external")
        with link:
            assert link.plant_channels == {"v_loss_frac"}
            with pytest.raises(UnsupportedChannelError, match="omega_loss_frac"):
                run(link, 0.1, 0.05)
    finally:
        node.stop()


def test_external_node_serves_two_runs_in_a_row(bus_cfg):
    node = CanDriveNode(make_plant_factory("reference", ROBOT, INITIAL), **bus_cfg).start_thread()
    try:
        a = run(can_link(bus_cfg, node="external"), 0.5, 0.2)
        b = run(can_link(bus_cfg, node="external"), 0.5, 0.2)
    finally:
        node.stop()
    assert a.completed and b.completed and a.metrics == b.metrics


def test_no_node_no_heartbeat(bus_cfg):
    with pytest.raises(LinkInitializationError, match="no heartbeat from drive node 1 .* within 0.3 s"):
        can_link(bus_cfg, node="external", start_timeout_s=0.3)


def test_process_node_refuses_the_virtual_bus():
    with pytest.raises(LinkInitializationError, match="cannot serve the virtual interface"):
        CanLink(ROBOT, INITIAL, DT, node="process", plant="reference")


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log"])
def test_frame_log_decodes_with_cantools(bus_cfg, tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    link = can_link(bus_cfg, log_file=path)
    res = run(link, 0.2, 0.1)
    assert res.completed and path.stat().st_size > 0
    counts: dict[str, int] = {}
    syncs, torques = [], []
    with can.LogReader(str(path)) as reader:
        for msg in reader:
            assert not msg.is_error_frame
            name = DB.get_message_by_frame_id(msg.arbitration_id).name
            d = DB.decode_message(msg.arbitration_id, msg.data)  # raises on anything malformed
            counts[name] = counts.get(name, 0) + 1
            if name == "SYNC":
                syncs.append(d["sync_counter"])
            elif name == "TorqueCmd":
                torques.append(d)
    n = res.ticks
    assert syncs == [(k + 1) % 256 for k in range(n)]
    assert counts["TorqueCmd"] == n + 1 and torques[-1] == {"tau_left_nm": 0.0, "tau_right_nm": 0.0}
    for name in ("WheelFbLeft", "WheelFbRight", "PoseXY", "PoseTheta"):
        assert counts[name] == n + 1  # the initial feedback, then one per SYNC
    assert counts["NodeCommand"] == 2 and counts.get("HeartbeatDrive", 0) >= 1
    assert counts["PlantFaultLoss"] >= 1 and counts["PlantFaultMass"] == n - 1  # sin(0) = 0: no change at tick 0


def test_bad_log_suffix():
    with pytest.raises(LinkInitializationError, match=r"log_file: must end in \.blf, \.asc, \.log"):
        CanLink(ROBOT, INITIAL, DT, plant="reference", log_file="run.txt",
                channel=f"wmr-log-{uuid.uuid4().hex[:6]}")


def test_wall_mode_exchanges_without_blocking(bus_cfg):
    link = can_link(bus_cfg, mode="wall")
    assert link.time_mode == "wall"
    try:
        m0 = link.start()
        assert m0.t_s == 0.0 and link.rx_count == 1
        n = 200
        for _ in range(n):
            seen = link.rx_count
            link.exchange(0.5, 0.5, DT)
            deadline = time.monotonic() + 5.0  # bounded wait for the answer (not a timing check)
            while link.rx_count == seen and time.monotonic() < deadline:
                f = link._bus.recv(0.01)
                if f is not None:
                    link._on_frame(f)
        m = link.exchange(0.0, 0.0, DT)
        st = link.stats()
        assert st["lost"] == 0 and st["measurements"] >= n + 1
        assert m.v_mps > 0 and len(link.latency_ns) >= n
        # the drive goes silent: feedback turns stale, the age grows (the loop's watchdog)
        # The answer to the last command may still be unread in the link's socket when
        # stop() returns (seen on vcan0: queued up to 100 ms before, while stop() joined the
        # node thread), and the link is already stale then. Wait until nothing has come for
        # 0.2 s (bounded), then no frame may come at all and the age only grows.
        link._node.stop()
        deadline = time.monotonic() + 5.0
        while link.feedback_age_s() < 0.2 and time.monotonic() < deadline:
            link.exchange(0.0, 0.0, DT)
            time.sleep(0.001)
        assert link.is_stale()
        seen, age0 = link.rx_count, link.feedback_age_s()
        quiet_until = time.monotonic() + 0.1
        while time.monotonic() < quiet_until:
            link.exchange(0.0, 0.0, DT)
            time.sleep(0.001)
        assert link.is_stale() and link.rx_count == seen
        assert link.feedback_age_s() >= age0 + 0.1
    finally:
        link.shutdown()


@pytest.mark.fmu
def test_node_serves_the_plant_fmu_like_the_fmu_link():
    from wmr_hil.bridges.fmu import FmuLink
    fmu = run(FmuLink(ROBOT, INITIAL), 2.0, 1.0)
    cfg = {"interface": "virtual", "channel": f"wmr-fmu-{uuid.uuid4().hex[:6]}"}
    res = run(CanLink(ROBOT, INITIAL, DT, **cfg, plant="fmu"), 2.0, 1.0)
    assert res.completed
    for k, v in fmu.metrics.items():
        assert res.metrics[k] == pytest.approx(v, rel=REL_TRACKING, abs=1e-12), k
