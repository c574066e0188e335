"""Protocol authority: only the run's own peer is obeyed.

zenoh: the node obeys START, STOP, SYNC and CMD only from the link that opened the
session (its session id is in every message) and counts the rest; a sequence number far
from the expected one is refused at once; the link takes STATE only from its own session.
CAN (no sender authentication on the bus): feedback frames from two senders under one id
(identical repeats beyond CAN's own double reception, or other data under one counter)
are a bus fault that stops the run safely."""

from __future__ import annotations

import threading
import time
import uuid

import can
import pytest

from test_can_link import DB, DT, INITIAL, ROBOT, Listener, controller, last_torque, run
from wmr_hil.bridges.can import CanDriveNode, CanLink, make_plant_factory
from wmr_hil.exceptions import LinkOperationError, PlantError
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlantLink

zenoh = pytest.importorskip("zenoh")
from wmr_hil.bridges import zenoh as zb  # noqa: E402
from wmr_hil.bridges.zenoh import wire  # noqa: E402
from test_zenoh_link import side_session, until  # noqa: E402


# -- zenoh ---------------------------------------------------------------------------------

@pytest.fixture
def lockstep_link():
    link = zb.ZenohLink(dt_s=1e-3, node="thread", plant="reference")
    evil = side_session(link.connect_endpoints + link.listen_endpoints)
    k = link.keys
    pubs = {key: evil.declare_publisher(key) for key in (k.sync, k.cmd, k.state)}
    until(lambda: all(p.matching_status.matching for p in pubs.values()), what="injector matched")
    try:
        yield link, pubs
    finally:
        evil.close()
        link.shutdown()


def _step_equal(link, ref, n=50, tau=(0.5, 0.4)):
    for _ in range(n):
        assert link.exchange(*tau, 1e-3) == ref.exchange(*tau, 1e-3)


@pytest.mark.zenoh
def test_foreign_start_stop_sync_cmd_are_counted_and_ignored(lockstep_link):
    """The issue's attack: a START from elsewhere mid-run reset the plant. Now the run goes
    on exactly as the reference plant, and the node counts every foreign message."""
    link, pubs = lockstep_link
    k = link.keys
    ref = ReferencePlantLink(RobotParams(), InitialState())
    assert link.start() == ref.start()
    _step_equal(link, ref)
    other = wire.new_session()
    injected = [(k.sync, zb.encode_start(0, "lockstep", 1e-3, other)),
                (k.sync, zb.encode_sync(link._seq + 1, 1e-3, 20.0, -20.0, (), other)),
                (k.sync, zb.encode_stop(link._seq + 2, other)),
                (k.cmd, zb.encode_cmd(link._seq + 3, 20.0, 20.0, (), other)),
                (k.sync, zb.encode_start(0, "lockstep", 1e-3))]  # no session at all
    for key, buf in injected:
        pubs[key].put(buf)
    until(lambda: link.node_stats()["foreign"] == len(injected), what="foreign counted")
    _step_equal(link, ref)  # nothing injected reached the plant
    st = link.node_stats()
    assert st["start"] == 1 and st["foreign"] == len(injected) and st["malformed"] == 0
    assert link.stats()["foreign"] == 2  # the node's refusals of the two STARTs: not ours


@pytest.mark.zenoh
def test_a_far_sequence_number_is_refused_at_once_not_waited_for(lockstep_link):
    """A SYNC with a huge sequence number, even under the link's own session (a peer that
    read it off the wire), is refused: the node neither steps nor adopts it, and the
    link's next SYNC is answered at once."""
    link, pubs = lockstep_link
    ref = ReferencePlantLink(RobotParams(), InitialState())
    link.start(), ref.start()
    _step_equal(link, ref, 20)
    pubs[link.keys.sync].put(zb.encode_sync(2**62, 1e-3, 20.0, 20.0, (), link.session_id))
    until(lambda: link.node_stats()["seq_refused"] == 1, what="refused")
    t0 = time.monotonic()
    _step_equal(link, ref, 20)
    assert time.monotonic() - t0 < 5.0  # answered, not stalled until a timeout
    assert link.node_stats()["sync"] == 40


@pytest.mark.zenoh
def test_the_link_takes_state_only_from_its_own_session(lockstep_link):
    link, pubs = lockstep_link
    ref = ReferencePlantLink(RobotParams(), InitialState())
    link.start(), ref.start()
    fake = zb.encode_state(link._seq + 1, (9.0,) * 8, wire.new_session())
    stop = threading.Event()

    def flood():  # a foreign STATE for the very sequence number the link waits for
        while not stop.is_set():
            pubs[link.keys.state].put(zb.encode_state(link._seq + 1, (9.0,) * 8, 12345))
            time.sleep(0.0005)

    th = threading.Thread(target=flood, daemon=True)
    th.start()
    try:
        pubs[link.keys.state].put(fake)
        _step_equal(link, ref, 100)
    finally:
        stop.set()
        th.join(2)
    assert link.stats()["foreign"] > 0


@pytest.mark.zenoh
def test_a_second_controller_is_refused_while_the_first_runs():
    port = zb.free_port()
    ep = zb.loopback_endpoint(port)
    node = zb.ZenohPlantNode(plant="reference", listen=[ep], connect=[])
    node.start_thread()
    a = b = None
    try:
        a = zb.ZenohLink(dt_s=1e-3, node="external", endpoint=ep, plant="reference")
        b = zb.ZenohLink(dt_s=1e-3, node="external", endpoint=ep, plant="reference")
        a.start()
        a.exchange(0.1, 0.1, 1e-3)
        with pytest.raises(PlantError, match="serving another controller"):
            b.start()
        a.exchange(0.1, 0.1, 1e-3)  # the owner is undisturbed
        a.shutdown()  # STOP: the node is free again
        until(lambda: node.owner is None, what="released")
        b.start()
        b.exchange(0.1, 0.1, 1e-3)
        assert node.owner == b.session_id and node.stats["foreign"] == 1
    finally:
        for lk in (a, b):
            if lk is not None:
                lk.shutdown()
        node.stop()


@pytest.mark.zenoh
def test_wall_clock_foreign_commands_never_move_the_robot():
    link = zb.ZenohLink(dt_s=1e-3, node="thread", plant="reference", mode="wall")
    evil = side_session(link.connect_endpoints + link.listen_endpoints)
    k = link.keys
    cmd, state = evil.declare_publisher(k.cmd), evil.declare_publisher(k.state)
    until(lambda: cmd.matching_status.matching and state.matching_status.matching, what="matched")
    try:
        link.start()
        other = wire.new_session()
        for i in range(200):  # full torque from someone else, and a far STATE under our session
            cmd.put(zb.encode_cmd(10**6 + i, 20.0, 20.0, (), other))
            link.exchange(0.0, 0.0, 1e-3)
            time.sleep(0.001)
        state.put(zb.encode_state((link._last_rx_seq or 0) + 10**9, (5.0,) * 8, link.session_id))
        time.sleep(0.05)
        m = link.exchange(0.0, 0.0, 1e-3)
        seq0 = link._last_rx_seq
        time.sleep(0.05)
        link.exchange(0.0, 0.0, 1e-3)
        assert link._last_rx_seq > seq0  # not stalled behind the far STATE
        assert m.x_m == 0.0 and m.v_mps == 0.0  # zero torque held: the robot never moved
        assert link.seq_refused == 1
        assert link.node_stats()["foreign"] >= 200
    finally:
        evil.close()
        link.shutdown()


# -- CAN -----------------------------------------------------------------------------------

def _node(channel: str, initial: InitialState = INITIAL) -> CanDriveNode:
    return CanDriveNode(make_plant_factory("reference", ROBOT, initial), interface="virtual",
                        channel=channel).start_thread()


@pytest.mark.can
@pytest.mark.parametrize("twin", ["identical", "conflicting"])
def test_two_drive_nodes_under_one_id_are_a_bus_fault(twin):
    """A second node answering as drive node 1: the same answers (a copy serving the same
    plant) or other answers (another plant state) under the same counters."""
    ch = f"wmr-twin-{uuid.uuid4().hex[:8]}"
    nodes = [_node(ch), _node(ch, INITIAL if twin == "identical" else InitialState(theta_rad=0.3))]
    lis = Listener({"interface": "virtual", "channel": ch})
    link = CanLink(ROBOT, INITIAL, DT, interface="virtual", channel=ch, node="external")
    try:
        with pytest.raises(LinkOperationError, match="bus fault: two senders of Wheel|bus fault: two senders of Pose") as ei:
            run(link, 2.0, 1.0)
    finally:
        for n in nodes:
            n.stop()
    res = ei.value.result
    assert not res.completed and res.ticks <= 3  # found in the first cycles
    assert ("other data" in res.stop_reason) == (twin == "conflicting")
    assert last_torque(lis.drain()) == {"tau_left_nm": 0.0, "tau_right_nm": 0.0}
    st = link.stats()
    assert st["duplicate"] >= 1 and (st["conflicting"] >= 1) == (twin == "conflicting")


@pytest.mark.can
def test_one_repeated_frame_is_cans_own_double_reception_not_a_fault():
    """CAN may deliver a frame twice (an error in the last bit of EOF): one repeat is
    counted, the run goes on and equals a clean run."""
    ch = f"wmr-dup-{uuid.uuid4().hex[:8]}"
    clean_link = CanLink(ROBOT, INITIAL, DT, interface="virtual", channel=ch + "c", plant="reference")
    clean = run(clean_link, 1.0, 0.5)
    seen: list[can.Message] = []
    spy = can.Bus(interface="virtual", channel=ch)
    fb = DB.get_message_by_name("WheelFbLeft").frame_id

    def repeat(k, _t):
        while (m := spy.recv(0)) is not None:
            if m.arbitration_id == fb:
                seen.append(m)
        if k == 300 and seen:
            last = seen[-1]
            spy.send(can.Message(arbitration_id=last.arbitration_id, data=last.data,
                                 is_extended_id=False))

    link = CanLink(ROBOT, INITIAL, DT, interface="virtual", channel=ch, plant="reference")
    try:
        res = run(link, 1.0, 0.5, on_tick=repeat)
    finally:
        spy.shutdown()
    assert res.completed and res.metrics == clean.metrics
    assert link.stats()["duplicate"] == 1 and link.stats()["conflicting"] == 0
