"""bridges/can/vbus.py: python-can's virtual bus with a send that copies each frame without
``copy.deepcopy``, delivering exactly what python-can's own ``VirtualBus`` delivers, and
sharing its channels with plain ``can.Bus(interface="virtual")`` buses."""

from __future__ import annotations

import uuid

import can
import pytest
from can.interfaces.virtual import VirtualBus

from wmr_hil.bridges.can import vbus
from wmr_hil.bridges.can.faultbus import open_bus
from wmr_hil.bridges.can.vbus import FastVirtualBus, fast_send_supported, virtual_bus

FRAMES = [
    can.Message(arbitration_id=0x101, data=bytearray(b"\x00\x01\x02\x03\x04\x05\x06\x07"),
                is_extended_id=False, timestamp=1.25),
    can.Message(arbitration_id=0x1ABCDEF, data=b"\xff", is_extended_id=True),
    can.Message(arbitration_id=0x80, data=b"", is_extended_id=False),  # a SYNC
    can.Message(arbitration_id=0x123, is_remote_frame=True, dlc=8, is_extended_id=False),
    can.Message(arbitration_id=0x20000004, is_error_frame=True, data=bytearray(8)),
    can.Message(arbitration_id=0x7FF, data=bytearray(range(64)), is_fd=True, bitrate_switch=True,
                error_state_indicator=True, is_extended_id=False),
]


def fields(m: can.Message, with_time: bool = True) -> tuple:
    t = (m.timestamp,) if with_time else ()
    return t + (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_error_frame, m.dlc,
                bytes(m.data), type(m.data), m.is_fd, m.is_rx, m.bitrate_switch,
                m.error_state_indicator, m.channel)


def deliveries(cls, own: bool, preserve: bool) -> list[list[tuple]]:
    """Every frame sent by a ``cls`` bus: what a listener and the sender itself receive."""
    ch = f"vbus-{uuid.uuid4().hex[:8]}"
    tx = cls(channel=ch, receive_own_messages=own, preserve_timestamps=preserve)
    rx = VirtualBus(channel=ch)
    try:
        out = []
        for m in FRAMES:
            tx.send(m)
            got = [rx.recv(1.0)] + ([tx.recv(1.0)] if own else [])
            assert None not in got
            assert all(g is not m and g.data is not m.data for g in got)
            out.append([fields(g, with_time=preserve)[:-1] + (g.channel == ch,) for g in got])
        assert rx.recv(0.0) is None and tx.recv(0.0) is None
        return out
    finally:
        tx.shutdown()
        rx.shutdown()


@pytest.mark.parametrize("own", [False, True], ids=["not-own", "own"])
@pytest.mark.parametrize("preserve", [False, True], ids=["stamped", "preserved"])
def test_fast_send_delivers_what_python_can_delivers(own, preserve):
    assert deliveries(FastVirtualBus, own, preserve) == deliveries(VirtualBus, own, preserve)


def test_a_copy_is_the_receivers_own():
    ch = f"vbus-{uuid.uuid4().hex[:8]}"
    tx, rx = FastVirtualBus(channel=ch), VirtualBus(channel=ch)
    try:
        m = can.Message(arbitration_id=0x101, data=bytearray(b"\x01\x02"), is_extended_id=False)
        tx.send(m)
        m.data[0] = 0xEE  # the sender reuses its message
        assert bytes(rx.recv(1.0).data) == b"\x01\x02"
    finally:
        tx.shutdown()
        rx.shutdown()


def test_errors_are_python_cans():
    ch = f"vbus-{uuid.uuid4().hex[:8]}"
    tx, small = FastVirtualBus(channel=ch), VirtualBus(channel=ch, rx_queue_size=1)
    try:
        tx.send(FRAMES[0])
        with pytest.raises(can.CanOperationError, match="one or more recipients"):
            tx.send(FRAMES[0], timeout=0.01)  # the listener's queue is full
    finally:
        small.shutdown()
        tx.shutdown()
    with pytest.raises(can.CanOperationError, match="closed bus"):
        tx.send(FRAMES[0])


def test_the_link_opens_it_and_it_shares_the_channel_with_plain_virtual_buses():
    assert fast_send_supported()  # the installed python-can is the one it was checked against
    ch = f"vbus-{uuid.uuid4().hex[:8]}"
    ours, plain = open_bus("virtual", ch), can.Bus(interface="virtual", channel=ch)
    try:
        assert type(ours) is FastVirtualBus and type(plain) is VirtualBus
        ours.send(FRAMES[0])
        got = plain.recv(1.0)
        assert (got.arbitration_id, bytes(got.data), got.is_rx, got.channel) == \
            (FRAMES[0].arbitration_id, bytes(FRAMES[0].data), True, ch)
        plain.send(FRAMES[1])
        assert ours.recv(1.0).arbitration_id == FRAMES[1].arbitration_id
    finally:
        ours.shutdown()
        plain.shutdown()


def test_another_python_can_gets_its_own_class(monkeypatch):
    """Where the VirtualBus lacks what the fast send reads, python-can's class is used."""
    monkeypatch.setattr(vbus, "_ATTRS", vbus._ATTRS + ("attribute_of_another_version",))
    assert fast_send_supported.__wrapped__() is False
    monkeypatch.setattr(vbus, "fast_send_supported", lambda: False)
    bus = virtual_bus(f"vbus-{uuid.uuid4().hex[:8]}")
    try:
        assert type(bus) is VirtualBus
    finally:
        bus.shutdown()
