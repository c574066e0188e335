"""Two senders under one feedback id on the cia402 and odrive profiles (issue 13): a second
node on the virtual bus answering as a drive is a bus fault, a safe stop naming the frame and
its id, zero torque commanded last; CAN's own double reception and late answers are not.
The budget itself (``bridges/can/profiles/senders.py``) is checked without a bus."""

from __future__ import annotations

import collections
import struct
import threading
import types

import can
import pytest

from wmr_hil.bridges.can.odrive import proto as op
from wmr_hil.bridges.can.senders import FeedbackBudget
from wmr_hil.bridges.can.senders import RECENT, TWIN_LIMIT, TWIN_WINDOW
from wmr_hil.exceptions import LinkOperationError
from wmr_hil.run.loop import run_realtime
from wmr_hil.control.metrics import MetricsAccumulator

from drives_helpers import DT, Listener, make_link  # noqa: E402
from test_can_link import case2_like, controller  # noqa: E402
from test_drives_link import bus_of, run  # noqa: E402

pytestmark = pytest.mark.can

#: the feedback id a twin copies, per profile (left drive: cia402 node 1, odrive node 0)
FEEDBACK = {"cia402": (0x181, "TPDO1 of cia402 drive left (node 1)"),
            "odrive": (op.frame_id(0, op.GET_ENCODER_ESTIMATES),
                       "Get_Encoder_Estimates of odrive drive left (node 0)")}


class Twin:
    """A second node on the bus under a drive's id: after ``after`` frames of ``fid`` it
    sends each one again, bit for bit (``conflicting=False``: a copy serving the same
    plant) or with other data (a bit of the velocity flipped: another drive).

    ``same_slot``: the copy is stamped 1 us after the original, as a node answering the
    same SYNC / torque pair, or CAN's own double reception, puts it on the bus: before the
    link can have sent its next SYNC (on a real bus the other answers of the cycle come
    between; the virtual bus has no frame time, and a lockstep cycle here can take less
    than one 135-us frame); else it is stamped when this thread gets to send it (late,
    often after the link's next SYNC: a copy that looks like the next answer)."""

    def __init__(self, bus_cfg: dict[str, str], fid: int, conflicting: bool, after: int = 0,
                 times: int | None = None, same_slot: bool = True, copies: int = 1):
        # virtual: stamp the copy ourselves; SocketCAN: the kernel stamps it (late)
        self.bus = can.Bus(**bus_cfg, **({"preserve_timestamps": True} if same_slot else {}))
        self.same_slot = same_slot
        self.fid, self.conflicting, self.after, self.times = fid, conflicting, after, times
        self.copies = copies
        self.seen = self.sent = 0
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            m = self.bus.recv(0.01)
            if m is None or m.arbitration_id != self.fid or m.is_remote_frame:
                continue
            self.seen += 1
            if self.seen <= self.after or (self.times is not None and self.sent >= self.times):
                continue
            data = bytearray(m.data)
            if self.conflicting:
                data[4] ^= 0x01  # cia402: velocity actual's 3rd byte; odrive: Vel_Estimate's lowest
            for _ in range(self.copies):
                self.bus.send(can.Message(arbitration_id=self.fid, data=bytes(data), is_extended_id=False,
                                          timestamp=m.timestamp + 1e-6 if self.same_slot else 0.0))
                self.sent += 1

    def close(self) -> None:
        self._stop.set()
        self._th.join(5.0)
        self.bus.shutdown()


def zero_torque_last(profile: str, frames: list[can.Message]) -> bool:
    if profile == "cia402":  # stop: RPDO1 (enable operation, 0) then RPDO1 (shutdown, 0)
        return all(all(f.data[2:4] == b"\x00\x00" for f in [g for g in frames if g.arbitration_id == i][-2:])
                   for i in (0x201, 0x202))
    tids = [op.frame_id(n, op.SET_INPUT_TORQUE) for n in (0, 1)]
    return all(struct.unpack("<f", [f for f in frames if f.arbitration_id == i][-1].data[:4])[0] == 0.0
               for i in tids)


@pytest.mark.parametrize("profile", ["cia402", "odrive"])
@pytest.mark.parametrize("twin", ["identical", "conflicting"])
def test_a_second_sender_under_a_drives_id_is_a_bus_fault_in_lockstep(tmp_path, profile, twin):
    link = make_link(tmp_path, profile)
    fid, name = FEEDBACK[profile]
    lis = Listener(bus_of(link))
    tw = Twin(bus_of(link), fid, twin == "conflicting", after=200)
    try:
        with pytest.raises(LinkOperationError) as ei:
            run(link, 2.0, 1.0)
    finally:
        tw.close()
    frames = lis.drain()
    res = ei.value.result
    msg = str(ei.value)
    assert f"can: bus fault: two senders of {name} (id 0x{fid:03X}) on virtual '{link.settings.channel}'" in msg
    assert "stopping the run" in msg
    if twin == "conflicting":  # at once
        assert "other data than the last" in msg, msg
    else:  # from the TWIN_LIMIT-th copy; a copy this thread sent more than RECENT cycles
        # late (a loaded machine) is no longer recognised as one: other data, a fault as well
        assert f"{TWIN_LIMIT} identical frames beyond" in msg or "other data than the last" in msg, msg
    # the twin starts after its 200th frame; found at once (other data) or at the
    # TWIN_LIMIT-th identical frame, within a few cycles either way: the twin is a thread,
    # and on a loaded machine its copies lag; one RECENT cycles late is other data (a fault)
    assert not res.completed and 195 <= res.ticks <= 200 + TWIN_LIMIT + RECENT, res.ticks
    st = link.stats()
    assert st["duplicate"] >= 1 and (st["conflicting"] >= 1 or twin == "identical")
    assert zero_torque_last(profile, frames)


@pytest.mark.parametrize("profile", ["cia402", "odrive"])
def test_one_repeated_frame_is_cans_double_reception_not_a_fault(tmp_path, profile):
    """CAN may deliver a frame twice: one identical repeat is counted and not used; the run
    equals a clean one."""
    clean = run(make_link(tmp_path, profile))
    link = make_link(tmp_path, profile)
    fid, _ = FEEDBACK[profile]
    tw = Twin(bus_of(link), fid, conflicting=False, after=300, times=1)
    try:
        res = run(link)
    finally:
        tw.close()
    assert tw.sent == 1
    assert res.completed and res.metrics == clean.metrics
    assert link.stats()["duplicate"] == 1 and link.stats()["conflicting"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("profile", ["cia402", "odrive"])
def test_a_second_sender_is_a_bus_fault_on_the_wall_clock(tmp_path, profile):
    """Wall clock (the ODrive axes on their own 1 ms clock, odrive.encoder_rate_ms): a copy
    of every encoder frame / TPDO1 with other data, from 0.5 s on, sent late (when the
    twin's thread gets to it): frames beyond what the SYNCs / the axes' rate explain. Three
    copies of each: the wall loop holds the GIL most of the time, and on a loaded machine this
    thread may copy only a fraction of the frames (the rate check needs more than 1/4 more)."""
    link = make_link(tmp_path, profile, mode="wall", sections={profile: {"heartbeat_timeout_s": 1.0}})
    fid, name = FEEDBACK[profile]
    lis = Listener(bus_of(link))
    tw = Twin(bus_of(link), fid, conflicting=True, after=500, same_slot=False, copies=3)
    met = MetricsAccumulator(0.2, 3.0, 1.5)
    try:
        with pytest.raises(LinkOperationError) as ei:  # the twin, not the host, is judged
            run_realtime(link, controller(), case2_like(1.5), DT, 3.0, met, handle_signals=False,
                         watchdog_timeout_s=1.0, max_plant_lag_s=1.0, max_missed_fraction=None)
    finally:
        tw.close()
    frames = lis.drain()
    res = ei.value.result
    assert f"can: bus fault: two senders of {name} (id 0x{fid:03X})" in str(ei.value)
    # the copies carry other data than the drive's; three alike may be judged as repeats first
    assert ("other data than the last" in str(ei.value)
            or f"{TWIN_LIMIT} identical frames beyond" in str(ei.value)) and not res.completed
    assert tw.sent >= 1 and res.ticks < 3000
    assert zero_torque_last(profile, frames)


# -- the budget, without a bus ------------------------------------------------------------------

def fake_link():
    failed: list[str] = []
    counts = collections.Counter()
    lk = types.SimpleNamespace(counts=counts, failed=failed,
                               settings=types.SimpleNamespace(interface="virtual", channel="x"))
    lk.fail = failed.append  # the LinkPort members the budget uses
    lk.count = lambda key, n=1: counts.update({key: n})
    return lk


def test_answers_late_by_up_to_cap_cycles_are_explained():
    lk = fake_link()
    b = FeedbackBudget(lk, {0x181: "TPDO1 a", 0x182: "TPDO1 b"}, 2, "one per SYNC sent")
    for c in range(100):
        b.grant(0.0)
        if c % 10 == 9:  # every 10th cycle 0x181's answer comes one cycle late, with the next one
            continue
        assert b.admit(0x182, bytes([c]), 0.0)
        assert b.admit(0x181, bytes([c]), 0.0)
        if c % 10 == 0 and c:
            assert b.admit(0x181, bytes([c, 1]), 0.0)  # the late one
    assert lk.failed == [] and lk.counts["duplicate"] == 0


def test_on_the_wall_clock_a_burst_of_late_answers_is_lateness_not_a_second_sender():
    """Issue 20: a CiA 402 drive (a simulated one's thread on a loaded host) 300 cycles
    behind answers the SYNCs it missed in a burst, each with new data: every answer is
    explained (the grants reach over senders.LATE_HORIZON_S); then a twin is still found."""
    from wmr_hil.bridges.can.senders import LATE_HORIZON_S, wall_cap
    lk = fake_link()
    cap = wall_cap(1e-3)
    assert cap >= LATE_HORIZON_S / 1e-3 and wall_cap(1e-3, 5.0) > 5.0 / 1e-3 >= cap
    b = FeedbackBudget(lk, {0x181: "TPDO1 a"}, cap, "one per SYNC sent")
    n = 0
    for c in range(300):  # 300 SYNCs sent, no answer read
        b.grant(float(c))
    for c in range(300):  # the burst, each frame stamped after the last SYNC
        assert b.admit(0x181, n.to_bytes(4, "little"), 400.0)
        n += 1
    assert lk.failed == [] and lk.counts["duplicate"] == 0
    b.grant(300.0)  # caught up; then a second node answers the next SYNC with other data
    assert b.admit(0x181, n.to_bytes(4, "little"), 400.5)
    assert lk.failed == []
    assert not b.admit(0x181, b"\xff\xff\xff\xff", 400.6)
    assert len(lk.failed) == 1 and "two senders of TPDO1 a (id 0x181)" in lk.failed[0]


def test_identical_surpluses_are_a_fault_from_twin_limit_within_the_window():
    lk = fake_link()
    b = FeedbackBudget(lk, {0x181: "TPDO1 a"}, 2, "one per SYNC sent")
    for c in range(3 * TWIN_WINDOW):  # one double reception every TWIN_WINDOW cycles: never a fault
        b.grant(0.0)
        assert b.admit(0x181, b"\x01", 0.0)
        if c % TWIN_WINDOW == 0:
            assert not b.admit(0x181, b"\x01", 0.0)
    assert lk.failed == [] and lk.counts["duplicate"] == 3
    for _ in range(TWIN_LIMIT):  # a copy of every answer
        b.grant(0.0)
        b.admit(0x181, b"\x01", 0.0)
        b.admit(0x181, b"\x01", 0.0)
    assert len(lk.failed) == 1 and f"{TWIN_LIMIT} identical frames beyond one per SYNC sent" in lk.failed[0]
    assert "TPDO1 a (id 0x181) on virtual 'x'" in lk.failed[0]


def test_on_the_wall_clock_time_grants_at_the_rate_and_a_doubled_rate_drains_it():
    lk = fake_link()
    rate = 1000.0
    b = FeedbackBudget(lk, {0x009: "enc"}, TWIN_WINDOW, "the axes' rate", rate)
    t = 0.0
    for k in range(2000):  # on rate, with a 40 ms stall of the sender then its burst
        t += 1e-3
        if 1000 <= k < 1040:
            continue
        if k == 1040:
            for j in range(40):
                assert b.admit(0x009, struct.pack("<ff", k, j), t)
        assert b.admit(0x009, struct.pack("<ff", k, 0.0), t)
    assert lk.failed == []
    n = 0
    while not lk.failed and n < 1000:  # a second axis under the same id, at the same rate
        t += 1e-3
        n += 1
        b.admit(0x009, struct.pack("<ff", 1.0, n), t)
        b.admit(0x009, struct.pack("<ff", 2.0, n), t)
    # the 64 saved grants drain at 2 - 1.25 per period
    assert lk.failed and n <= TWIN_WINDOW / 0.75 + 2, n
    assert "a frame beyond the axes' rate with other data than the last 8 explained" in lk.failed[0]


def test_a_copy_stamped_before_the_next_sync_stays_a_copy_when_read_after_it():
    """Read order is not bus order: a copy of answer n stamped before SYNC n+1 but read after
    answer n+1 is charged to SYNC n (a repeat), not taken as answer n+1."""
    lk = fake_link()
    b = FeedbackBudget(lk, {0x181: "TPDO1 a"}, 2, "one per SYNC sent")
    b.grant(1.0)
    assert b.admit(0x181, b"\x01", 1.1)
    b.grant(2.0)
    assert b.admit(0x181, b"\x02", 2.1)
    assert not b.admit(0x181, b"\x01", 1.2)  # the copy of answer 1
    b.grant(3.0)
    assert b.admit(0x181, b"\x03", 3.1)  # answer 3 is explained as usual
    assert lk.failed == [] and lk.counts["duplicate"] == 1 and lk.counts["conflicting"] == 0
    assert not b.admit(0x181, b"\x09", 2.5)  # other data on the bus before SYNC 3: a second sender
    assert len(lk.failed) == 1 and "other data than the last 3 explained" in lk.failed[0]


def test_a_bad_encoder_rate_is_named(tmp_path):
    from wmr_hil.bridges.can.settings import load_settings
    from wmr_hil.exceptions import ConfigError

    from drives_helpers import link_config
    f = link_config(tmp_path, "odrive", odrive={"encoder_rate_ms": 0.0})
    with pytest.raises(ConfigError, match=r"odrive.encoder_rate_ms: must be > 0, got 0.0"):
        load_settings(f)


def test_on_the_wall_clock_a_senders_jitter_from_the_first_frame_is_not_a_twin():
    """The simulated axes step the plant, then send: a slow step then a fast one puts two
    frames 0.15 ms apart. From the cyclic phase's first frame on (identical frames: the
    robot at rest), this is no twin."""
    lk = fake_link()
    b = FeedbackBudget(lk, {0x029: "enc"}, TWIN_WINDOW, "the axes' rate", 1000.0)
    t = 0.0
    for k in range(1000):
        t += 1.85e-3 if k % 2 else 0.15e-3
        b.grant(t)
        assert b.admit(0x029, bytes(8), t), k
    assert lk.failed == [] and lk.counts["duplicate"] == 0
