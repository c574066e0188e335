"""python-can's ``virtual`` interface with a cheaper send.

``can.interfaces.virtual.VirtualBus.send`` gives every receiver its own copy of the frame
through ``copy.deepcopy`` (``Message.__deepcopy__``, then ``deepcopy`` of the data
``bytearray`` by its ``__reduce_ex__`` and of the sender's channel, with the memo
bookkeeping): about two thirds of the cost of a frame on the virtual bus, and a lockstep
CAN tick moves seven frames. :class:`FastVirtualBus` makes the same copy directly: a new
``Message`` with every field of the sent one, the data in a new ``bytearray``, and the
timestamp, channel and ``is_rx`` python-can sets on each copy. Nothing else differs: it
is a ``VirtualBus`` (same channel registry, so it shares a channel with plain
``can.Bus(interface="virtual")`` instances either way, same receive path, same errors).

:func:`fast_send_supported` checks, once, that the installed python-can's VirtualBus has
the attributes this send relies on and that a copy made here equals python-can's own;
where not, :func:`virtual_bus` opens the stock class.
"""

from __future__ import annotations

import queue
import time
from functools import lru_cache
from typing import Any

import can
from can.interfaces.virtual import VirtualBus

#: the Message fields a copy carries over unchanged (python-can's __deepcopy__'s, less
#: timestamp and channel, which send sets; data is copied)
_FIELDS = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "dlc",
           "is_fd", "bitrate_switch", "error_state_indicator")
#: what python-can's VirtualBus.send reads of itself
_ATTRS = ("channel", "queue", "receive_own_messages", "preserve_timestamps", "channel_id",
          "_check_if_open")


class FastVirtualBus(VirtualBus):
    """A ``VirtualBus`` whose ``send`` copies each frame without ``copy.deepcopy``."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        own, skip_own = self.queue, not self.receive_own_messages
        cid, data = self.channel_id, msg.data
        aid, ext, rtr, err, dlc = (msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                                   msg.is_error_frame, msg.dlc)
        fd, brs, esi = msg.is_fd, msg.bitrate_switch, msg.error_state_indicator
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is own and skip_own:
                continue
            copy = can.Message(timestamp=timestamp, arbitration_id=aid, is_extended_id=ext,
                               is_remote_frame=rtr, is_error_frame=err, channel=cid, dlc=dlc,
                               data=bytearray(data) if data is not None else None, is_fd=fd,
                               is_rx=bus_queue is not own, bitrate_switch=brs,
                               error_state_indicator=esi)
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")


def _fields(m: can.Message) -> tuple:
    return (m.timestamp, m.channel, m.is_rx, bytes(m.data), type(m.data)) + tuple(
        getattr(m, f) for f in _FIELDS)


@lru_cache(maxsize=1)
def fast_send_supported() -> bool:
    """Whether this python-can's VirtualBus is the one :class:`FastVirtualBus` was written
    against: the attributes its send reads exist, and a frame sent both ways arrives
    with equal fields (data a fresh ``bytearray``, not the sender's)."""
    ch = object()
    buses: list[VirtualBus] = []
    try:
        fast = FastVirtualBus(channel=ch, preserve_timestamps=True)
        buses.append(fast)
        stock = VirtualBus(channel=ch, preserve_timestamps=True)
        buses.append(stock)
        listener = VirtualBus(channel=ch)
        buses.append(listener)
        if not all(hasattr(fast, n) for n in _ATTRS):
            return False
        sent = can.Message(timestamp=12.5, arbitration_id=0x1AB, is_extended_id=False,
                           data=bytearray(b"\x01\x02\x03"), dlc=3, channel="sender")
        fast.send(sent)
        by_fast = [listener.recv(0.0), stock.recv(0.0)]
        stock.send(sent)
        by_stock = [listener.recv(0.0), fast.recv(0.0)]
        if None in by_fast or None in by_stock:
            return False
        return (all(_fields(f) == _fields(r) for f, r in zip(by_fast, by_stock))
                and all(f.data is not sent.data for f in by_fast))
    except Exception:  # noqa: BLE001 - another python-can: use its own class
        return False
    finally:
        for bus in buses:
            bus.shutdown()


def virtual_bus(channel: Any, **extra: Any) -> VirtualBus:
    """The ``virtual`` interface on ``channel``: :class:`FastVirtualBus` where
    :func:`fast_send_supported`, else python-can's own ``VirtualBus``."""
    cls = FastVirtualBus if fast_send_supported() else VirtualBus
    return cls(channel=channel, **extra)
