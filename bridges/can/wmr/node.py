"""The plant end of the ``wmr`` protocol: a simulated two-wheel motor-driver node (and its
localisation) serving a plant link on the bus, as a thread or in its own process."""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from pathlib import Path
from typing import Any, Callable

import can

from wmr_hil.seam.link import Link
from wmr_hil.control.signals import Measurement

from ..faultbus import open_bus
from ..frames import (CMD_START, CMD_STOP, DEFAULT_DBC, FAULT_BAD_FRAME, FAULT_ERROR_FRAME, FAULT_PLANT,
                      FAULT_SYNC_GAP, MODE_CODE, NMT_OPERATIONAL, NMT_PRE_OPERATIONAL, NMT_STOPPED)
from ..plants import channel_mask
from ..serving import ServesOnThread
from .protocol import Protocol

log = logging.getLogger(__name__)


class CanDriveNode(ServesOnThread):
    """A simulated two-wheel motor-driver node (and localisation) serving a plant link.

    Latches TorqueCmd, honours the plant-fault frames, and on every SYNC steps its plant
    (lockstep: by the commanded dt; wall: by the time since its last step on its own
    ``perf_counter_ns`` clock, at most ``max_wall_step_s``) and answers with the four
    feedback frames carrying the SYNC counter. Sends HeartbeatDrive at ``heartbeat_hz``
    and at once after a NodeCommand. Bad frames are counted, never fatal.
    """

    THREAD_NAME = "can-drive-node"

    def __init__(self, plant_factory: Callable[[], Link], *, interface: str = "virtual",
                 channel: str = "vcan0", bitrate: int | None = None, drive_node_id: int = 1,
                 localisation_node_id: int = 2, heartbeat_hz: float = 10.0,
                 counts_per_rev: int = 4096, max_wall_step_s: float = 0.05,
                 dbc: str | Path = DEFAULT_DBC, bus: can.BusABC | None = None):
        self.proto = Protocol(dbc, drive_node_id, localisation_node_id)
        self._factory = plant_factory
        self.plant = plant_factory()
        self._plant_started = False
        self.heartbeat_period_s = 1.0 / heartbeat_hz
        self.counts_per_rev = counts_per_rev
        self.max_wall_step_ns = int(max_wall_step_s * 1e9)
        self._own_bus = bus is None
        self.bus = bus if bus is not None else open_bus(interface, channel, bitrate)
        self.state = NMT_PRE_OPERATIONAL
        self.mode = "lockstep"
        self.dt_s = 1e-3
        self.config_seq = 0
        self.fault_flags = 0
        self.tau = [0.0, 0.0]
        self._pf: dict[str, float] = {}
        self._angle = [0.0, 0.0]
        self._last_sync: int | None = None
        self._last_step_ns = 0
        self.counts = collections.Counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._inline = False
        self._next_hb = time.monotonic()
        self._closed = False
        p = self.proto
        self._id = {n: p.frame_id[n] for n in p.frame_id}
        self._m = p.msg
        handlers = {"SYNC": self._on_sync, "TorqueCmd": self._on_torque,
                    "PlantFaultMass": self._on_plant_fault, "PlantFaultLoss": self._on_plant_fault,
                    "NodeCommand": self._on_command}
        self._rx = {p.frame_id[n]: (n, p.msg[n].length, p.codec[n].decode, p.checks[n], h)
                    for n, h in handlers.items()}
        self._enc = {n: (p.frame_id[n], c.encode) for n, c in p.codec.items()}


    def serve(self, duration_s: float | None = None) -> None:
        """Serve until :meth:`request_stop` (or ``duration_s``): the node's main loop."""
        recv = self.bus.recv
        handle = self._handle
        end = None if duration_s is None else time.monotonic() + duration_s
        self._next_hb = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= self._next_hb:
                    self._send_heartbeat()
                    self._next_hb = now + self.heartbeat_period_s
                if end is not None and now >= end:
                    break
                msg = recv(min(0.1, max(0.0, self._next_hb - now)))
                if msg is not None:
                    handle(msg)
        except can.CanError as exc:
            if not self._stop.is_set():
                log.error("can drive node: bus failed: %s", exc)
        finally:
            if self._thread is None:  # served in the caller's thread (a process node)
                self._close()

    def pump(self) -> None:
        """Inline service (the link's thread, a virtual bus, lockstep): handle every frame
        already queued on this node's bus and send a heartbeat when one is due; never
        blocks. The node stays a peer on the bus: every frame still crosses python-can."""
        if self._closed or self._stop.is_set():
            return
        self._inline = True
        now = time.monotonic()
        if now >= self._next_hb:
            self._send_heartbeat()
            self._next_hb = now + self.heartbeat_period_s
        recv, handle = self.bus.recv, self._handle
        try:
            while (msg := recv(0.0)) is not None:
                handle(msg)
        except can.CanError as exc:
            log.error("can drive node: bus failed: %s", exc)
            self._stop.set()

    def _handle(self, msg: can.Message) -> None:
        """One received frame: count, check against the DBC (length, bounds), dispatch with
        the values as a tuple in the message's signal order."""
        counts = self.counts
        counts["rx"] += 1
        if msg.is_error_frame:
            counts["error_frames"] += 1
            self.fault_flags |= FAULT_ERROR_FRAME
            return
        spec = None if (msg.is_extended_id or msg.is_remote_frame) else self._rx.get(msg.arbitration_id)
        if spec is None:
            if msg.arbitration_id not in self.proto.name_of or msg.is_extended_id:
                counts["unknown_id"] += 1
            return
        name, length, decode, checks, h = spec
        if len(msg.data) != length:
            counts["bad_length"] += 1
            self.fault_flags |= FAULT_BAD_FRAME
            return
        try:
            d = decode(msg.data)
        except Exception:
            d = None
        if d is not None:
            for i, lo, hi in checks:
                if not lo <= d[i] <= hi:  # also NaN
                    d = None
                    break
        if d is None:
            counts["bad_payload"] += 1
            self.fault_flags |= FAULT_BAD_FRAME
            return
        h(name, d)

    # frames
    def _send(self, name: str, *values: Any) -> None:
        """One frame, the values in the message's signal order."""
        fid, encode = self._enc[name]
        self.bus.send(can.Message(arbitration_id=fid, is_extended_id=False, data=encode(*values)))
        self.counts["tx"] += 1

    def _send_heartbeat(self) -> None:
        # nmt_state, drive_mode, fault_flags, plant_channels, config_seq
        self._send("HeartbeatDrive", self.state, MODE_CODE[self.mode], self.fault_flags,
                   channel_mask(self.plant.plant_channels), self.config_seq)

    def _on_command(self, _name: str, d: tuple) -> None:
        command, drive_mode, config_seq, dt_ns = d
        self.tau = [0.0, 0.0]
        if command == CMD_START:
            self.mode = "wall" if drive_mode == 1 else "lockstep"
            self.dt_s = dt_ns / 1e9
            self.fault_flags = 0
            try:
                if self._plant_started:  # a fresh plant for every run
                    self.plant.shutdown()
                    self.plant = self._factory()
                self._plant_started = True
                self._pf = {}
                m = self.plant.start()
            except Exception as exc:
                log.error("can drive node: plant start failed: %s", exc)
                self.fault_flags |= FAULT_PLANT
                self.state = NMT_STOPPED
                self.config_seq = config_seq
                self._send_heartbeat()
                return
            self._angle = [0.0, 0.0]
            self._last_sync = 0
            self.state = NMT_OPERATIONAL
            self.config_seq = config_seq
            self._send_heartbeat()
            self._answer(m, 0)
            self._last_step_ns = time.perf_counter_ns()
        elif command == CMD_STOP:
            self.state = NMT_STOPPED
            self.config_seq = config_seq
            self._send_heartbeat()

    def _on_torque(self, _name: str, d: tuple) -> None:
        self.tau = [d[0], d[1]]  # tau_left_nm, tau_right_nm

    def _on_plant_fault(self, name: str, d: tuple) -> None:
        offered = self.plant.plant_channels
        for ch, v in zip(self.proto.codec[name].names, d):
            if ch in offered and self._pf.get(ch) != v:
                self.plant.set_plant_input(ch, v)
                self._pf[ch] = v

    def _on_sync(self, _name: str, d: tuple) -> None:
        if self.state != NMT_OPERATIONAL:
            return
        c = d[0]  # sync_counter
        if self._last_sync is not None and (c - self._last_sync) & 0xFF != 1:
            self.counts["sync_gaps"] += 1
            self.fault_flags |= FAULT_SYNC_GAP
        self._last_sync = c
        if self.mode == "lockstep":
            h = self.dt_s
        else:
            now = time.perf_counter_ns()
            h_ns = now - self._last_step_ns
            self._last_step_ns = now
            if h_ns > self.max_wall_step_ns:
                self.counts["clamped_steps"] += 1
                h_ns = self.max_wall_step_ns
            h = h_ns / 1e9
        try:
            m = self.plant.exchange(self.tau[0], self.tau[1], h)
            if not all(map(math.isfinite, m)):
                raise ValueError(f"non-finite measurement {tuple(m)}")
        except Exception as exc:
            log.error("can drive node: plant step failed: %s", exc)
            self.fault_flags |= FAULT_PLANT
            self.state = NMT_STOPPED
            self._send_heartbeat()
            return
        self.counts["steps"] += 1
        a = self._angle
        a[0] += m.wheel_left_radps * h
        a[1] += m.wheel_right_radps * h
        self._answer(m, c)

    def _answer(self, m: Measurement, c: int) -> None:
        k = self.counts_per_rev / (2.0 * math.pi)
        el = (int(round(self._angle[0] * k)) + 0x8000) % 0x10000 - 0x8000
        er = (int(round(self._angle[1] * k)) + 0x8000) % 0x10000 - 0x8000
        send = self._send
        send("WheelFbLeft", m.wheel_left_radps, el, c)
        send("WheelFbRight", m.wheel_right_radps, er, c)
        send("PoseXY", m.x_m, m.y_m)
        send("PoseTheta", m.theta_rad, c)

    def stats(self) -> dict[str, int]:
        return dict(self.counts)
