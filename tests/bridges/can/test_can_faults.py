"""The python-can bus wrapper that puts the fault layer's faults on CAN frames."""

import uuid

import can
import pytest

from wmr_hil.bridges.can import FaultInjectingBus
from wmr_hil.seam.frames import FrameFaultSpec

pytestmark = pytest.mark.can


@pytest.fixture
def pair():
    ch = f"faults-{uuid.uuid4().hex[:6]}"
    a, b = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    yield FaultInjectingBus(a), b
    a.shutdown()
    b.shutdown()


def frames(b, n):
    for i in range(n):
        b.send(can.Message(arbitration_id=0x100 + i, data=bytes([i]), is_extended_id=False))


def drain(bus, timeout=0.0):
    out = []
    while (f := bus.recv(timeout)) is not None:
        out.append(f.arbitration_id - 0x100)
    return out


def test_received_frames_lost_and_corrupted(pair):
    w, b = pair
    w.set_frame_faults([FrameFaultSpec("loss", "rx", probability=0.5, seed=3)], [])
    frames(b, 200)
    got = drain(w)
    assert 60 < len(got) < 140 and got == sorted(got)
    assert w.frame_counts["rx_loss"] == 200 - len(got)
    w.set_frame_faults([FrameFaultSpec("corruption", "rx", probability=1.0)], [])
    frames(b, 5)
    assert drain(w) == [] and w.frame_counts["rx_crc_errors"] == 5


def test_reorder_delivers_a_frame_after_the_next(pair):
    w, b = pair
    w.set_frame_faults([FrameFaultSpec("reorder", "rx", probability=1.0)], [])
    frames(b, 4)
    assert drain(w) == [1, 0, 3, 2]


def test_delay_holds_frames_back(pair):
    w, b = pair
    w.set_frame_faults([FrameFaultSpec("delay", "rx", delay_s=0.05)], [])
    frames(b, 3)
    assert drain(w) == []            # not due yet
    assert drain(w, timeout=0.5) == [0, 1, 2]


def test_sent_frames_lost_and_window_respected(pair):
    w, b = pair
    w.set_frame_faults([], [FrameFaultSpec("loss", "tx", probability=1.0, start_s=1.0,
                                                   end_s=2.0)])
    w.fault_time_s = 0.5
    w.send(can.Message(arbitration_id=0x100, data=b"\x00", is_extended_id=False))
    w.fault_time_s = 1.5
    w.send(can.Message(arbitration_id=0x101, data=b"\x01", is_extended_id=False))
    assert drain(b) == [0] and w.frame_counts["tx_loss"] == 1


def test_error_frame_and_bus_off(pair):
    w, b = pair
    w.inject("error_frame")
    f = w.recv(0.0)
    assert f.is_error_frame and f.arbitration_id & 0x080
    w.inject("bus_off")
    assert w.recv(0.0).arbitration_id & 0x040 and w.state == can.BusState.ERROR
    with pytest.raises(can.CanOperationError, match="bus-off"):
        w.send(can.Message(arbitration_id=0x100, data=b"", is_extended_id=False))
