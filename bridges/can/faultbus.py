"""The bus at the bus interface: opening it (house rules), describing error frames, and the
fault layer's python-can bus wrapper (error frames, bus-off, frame loss/delay/reorder/corruption)."""

from __future__ import annotations

import collections
import time
from typing import Any, Sequence

import can

from wmr_hil.exceptions import LinkConfigError, LinkInitializationError
from wmr_hil.seam.frames import FrameFaultSpec

from .settings import _ERROR_CLASSES, FORBIDDEN_INTERFACES
from .vbus import virtual_bus

def describe_error_frame(msg: can.Message) -> str:
    classes = [name for bit, name in _ERROR_CLASSES if msg.arbitration_id & bit]
    what = ", ".join(classes) if classes else "unspecified class"
    return f"CAN error frame received ({what}; id 0x{msg.arbitration_id:X}, data {msg.data.hex() or '-'})"


class FaultInjectingBus:
    """A python-can bus wrapper at the bus interface: the fault layer's faults on frames.

    CAN-only faults, in the FMI-LS-BUS CAN operations' vocabulary:

    - ``error_frame`` (Bus Error): the next receive returns an error frame (bus error,
      protocol violation), as a controller reports one on a real bus;
    - ``bus_off`` (Status: bus-off): from then on the state is ``BusState.ERROR``, the next
      receive returns a bus-off error frame and sending fails.

    Frame faults (wall-clock runs; see :meth:`CanLink.install_frame_faults`), each frame
    in each direction decided by its own seeded stream, inside the fault's window of the
    loop's time ``fault_time_s``:

    - ``loss`` / ``burst_loss``: the frame is not delivered (received) or not sent;
    - ``corruption``: the frame fails its CRC and is discarded by the controller (counted
      as ``crc_errors``; classic CAN would also flag an error frame, which here would stop
      the run: the discard alone is what a corrupted frame costs the data stream);
    - ``delay``: the frame arrives ``delay_s`` late (received) or leaves late (sent);
    - ``reorder``: a received frame is held back and delivered after the next one.

    Everything else is delegated to the wrapped bus.
    """

    def __init__(self, bus: can.BusABC):
        self._bus = bus
        self._pending: collections.deque[can.Message] = collections.deque()
        self._off = False
        self.injected: list[str] = []
        self.fault_time_s = 0.0
        self._rx_faults: list[Any] = []
        self._tx_faults: list[Any] = []
        self._rx_delayed: collections.deque = collections.deque()  # (due_ns, msg)
        self._tx_delayed: collections.deque = collections.deque()
        self._held: can.Message | None = None
        self.frame_counts = collections.Counter()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)

    def inject(self, kind: str) -> None:
        if kind == "error_frame":
            err_id = 0x080 | 0x008
        elif kind == "bus_off":
            err_id = 0x040
            self._off = True
        else:
            raise ValueError(f"can fault: unknown kind '{kind}'; expected error_frame or bus_off")
        self.injected.append(kind)
        self._pending.append(can.Message(arbitration_id=err_id, is_error_frame=True,
                                         data=bytes(8), timestamp=time.time()))

    def set_frame_faults(self, rx: Sequence[FrameFaultSpec], tx: Sequence[FrameFaultSpec]) -> None:
        """``rx``/``tx``: the frame faults of each direction (:mod:`wmr_hil.seam.frames`)."""
        self._rx_faults, self._tx_faults = [s.start() for s in rx], [s.start() for s in tx]

    def _verdict(self, faults: list[Any], direction: str) -> tuple[str, float]:
        """What happens to the next frame: ("pass"|"drop"|"delay"|"hold", delay_s)."""
        t = self.fault_time_s
        for f in faults:
            if not (f.a <= t < f.b):
                continue
            k = f.kind
            if k in ("loss", "burst_loss", "corruption") and f.lost():
                self.frame_counts[f"{direction}_{'crc_errors' if k == 'corruption' else k}"] += 1
                return "drop", 0.0
            if k == "delay":
                return "delay", f.spec.delay_s
            if k == "reorder" and f.rng.random() < f.p:
                return "hold", 0.0
        return "pass", 0.0

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._pending:
            return self._pending.popleft()
        if not self._rx_faults:
            return self._bus.recv(timeout)
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            now = time.monotonic_ns()
            if self._rx_delayed and self._rx_delayed[0][0] <= now:
                return self._rx_delayed.popleft()[1]
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            if self._rx_delayed:
                due = (self._rx_delayed[0][0] - now) * 1e-9
                wait = due if wait is None else min(wait, due)
            f = self._bus.recv(wait)
            if f is None:
                if self._rx_delayed and self._rx_delayed[0][0] <= time.monotonic_ns():
                    continue
                if self._held is not None and (deadline is None or time.monotonic() >= deadline):
                    held, self._held = self._held, None  # nothing overtook it: deliver it now
                    return held
                if deadline is None or time.monotonic() < deadline:
                    continue
                return None
            if f.is_error_frame:
                return f
            verdict, delay = self._verdict(self._rx_faults, "rx")
            if verdict == "drop":
                continue
            if verdict == "delay":
                self._rx_delayed.append((time.monotonic_ns() + int(delay * 1e9), f))
                continue
            if verdict == "hold" and self._held is None:
                self._held = f
                self.frame_counts["rx_reordered"] += 1
                continue
            if self._held is not None:  # the newer frame overtakes the held one
                held, self._held = self._held, None
                self._pending.append(held)
            return f

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._off:
            raise can.CanOperationError("bus-off: the controller does not transmit")
        if self._tx_faults:
            now = time.monotonic_ns()
            while self._tx_delayed and self._tx_delayed[0][0] <= now:
                self._bus.send(self._tx_delayed.popleft()[1], timeout)
            verdict, delay = self._verdict(self._tx_faults, "tx")
            if verdict == "drop":
                return
            if verdict == "delay":
                self._tx_delayed.append((now + int(delay * 1e9), msg))
                return
        self._bus.send(msg, timeout)

    @property
    def state(self) -> can.BusState:
        return can.BusState.ERROR if self._off else self._bus.state

    def shutdown(self) -> None:
        self._bus.shutdown()


def open_bus(interface: str, channel: str, bitrate: int | None = None, **extra: Any) -> can.BusABC:
    """``can.Bus`` with our errors. The bitrate is passed only where the interface sets it."""
    if interface in FORBIDDEN_INTERFACES:
        raise LinkConfigError(
            f"bus.interface: '{interface}' is not allowed (loopback only); use virtual or socketcan")
    kw: dict[str, Any] = dict(interface=interface, channel=channel, **extra)
    if bitrate and interface not in ("virtual", "socketcan"):
        kw["bitrate"] = bitrate
    try:
        if interface == "virtual":  # python-can's virtual bus, its send without deepcopy
            return virtual_bus(channel, **extra)
        return can.Bus(**kw)
    except can.CanInterfaceNotImplementedError as exc:  # a name python-can does not know
        raise LinkConfigError(f"bus.interface: '{interface}' is not a python-can interface here: "
                              f"{exc}") from exc
    except Exception as exc:  # interfaces raise CanError, OSError, ValueError, ImportError...
        raise LinkInitializationError(
            f"bus: cannot open interface '{interface}' channel '{channel}': {exc}") from exc
