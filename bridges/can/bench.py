"""The simulated bench: one plant behind several simulated nodes on one bus.

A :class:`SimBench` owns the bus, the plant and one thread that receives every frame and
hands it to the handler registered for its id, and runs the timers (heartbeats, cyclic
messages). The drives of a profile register their handlers; the bench steps the plant once
per cycle with the wheel torques the drives apply, and its localisation node (when
``loc_node_id`` is set) then sends the pose, takes the plant-fault frames and announces in
its heartbeat which plant channels the plant honours.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from typing import Any, Callable

import can

from wmr_hil.seam.link import Link
from wmr_hil.control.signals import Measurement

from .drives_config import parse_misbehaviour
from .faultbus import open_bus
from .frames import FAULT_PLANT, NMT_OPERATIONAL
from .plants import channel_mask
from .pose import (
    decode_plant_fault,
    encode_localisation_heartbeat,
    encode_pose,
    localisation_ids,
)
from .serving import ServesOnThread

log = logging.getLogger(__name__)


class SimBench(ServesOnThread):
    """The plant and the bus loop shared by one profile's simulated drives."""

    THREAD_NAME = "can-sim-bench"

    def __init__(self, plant_factory: Callable[[], Link], *, interface: str = "virtual",
                 channel: str = "vcan0", bitrate: int | None = None, bus: can.BusABC | None = None,
                 loc_node_id: int | None = None, mode: str = "lockstep",
                 heartbeat_period_s: float = 0.05, max_wall_step_s: float = 0.05,
                 loc_heartbeat: str = "wmr", pose_counter_start: int = 0):
        self._factory = plant_factory
        self.plant = plant_factory()
        self._plant_started = False
        self._own_bus = bus is None
        self.bus = bus if bus is not None else open_bus(interface, channel, bitrate)
        self.mode = mode
        self.max_wall_step_s = max_wall_step_s
        self.handlers: dict[int, Callable[[can.Message], None]] = {}
        self.remote_handlers: dict[int, Callable[[can.Message], None]] = {}
        self._timers: list[list[Any]] = []  # [due_monotonic_s, fn(now) -> next due or None]
        self.m: Measurement | None = None
        self.m_prev: Measurement | None = None
        self.steps = 0
        self.stepped = True  # a reset is due before the first run
        self.plant_error: str | None = None
        self.counts = collections.Counter()
        self._pf: dict[str, float] = {}
        self._last_step_ns = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        self.loc_node_id = loc_node_id
        self.on_reset: list[Callable[[], None]] = []
        if loc_node_id is not None:
            ids = localisation_ids(loc_node_id)
            self._pose_ids = (ids["PoseXY"], ids["PoseTheta"])
            self._loc_hb_id = ids["Heartbeat"]
            self._loc_hb_period = heartbeat_period_s
            #: as a node of another make: its heartbeat (wmr, canopen, none), its counter's start
            self._loc_hb_kind = loc_heartbeat
            self._pose_c0 = pose_counter_start
            self.handlers[ids["PlantFaultMass"]] = self._on_plant_fault
            self.handlers[ids["PlantFaultLoss"]] = self._on_plant_fault
            self.add_timer(self._loc_heartbeat, heartbeat_period_s)


    def add_timer(self, fn: Callable[[float], float | None], period_s: float) -> None:
        """``fn(now)`` runs when due and returns the period until its next run (None: 10 ms)."""
        self._timers.append([time.monotonic() + period_s, fn])

    def serve(self, duration_s: float | None = None) -> None:
        """Receive and dispatch until :meth:`request_stop` (or ``duration_s``)."""
        recv, handlers, remote = self.bus.recv, self.handlers, self.remote_handlers
        end = None if duration_s is None else time.monotonic() + duration_s
        timers = self._timers
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                nxt = now + 0.1
                for t in timers:
                    if t[0] <= now:
                        period = t[1](now)
                        t[0] = now + (0.01 if period is None else period)
                    nxt = min(nxt, t[0])
                if end is not None and now >= end:
                    break
                msg = recv(max(0.0, nxt - time.monotonic()))
                if msg is None:
                    continue
                now = time.monotonic()
                if now >= nxt:  # timers first (after a stall, the heartbeat goes out before the answer)
                    for t in timers:
                        if t[0] <= now:
                            period = t[1](now)
                            t[0] = now + (0.01 if period is None else period)
                self.counts["rx"] += 1
                if msg.is_error_frame:
                    self.counts["error_frames"] += 1
                    continue
                if msg.is_extended_id:
                    self.counts["unknown_id"] += 1
                    continue
                h = (remote if msg.is_remote_frame else handlers).get(msg.arbitration_id)
                if h is None:
                    self.counts["unknown_id"] += 1
                    continue
                try:
                    h(msg)
                except ValueError as exc:  # a bad frame is counted, never fatal
                    self.counts["bad_frame"] += 1
                    log.debug("sim bench: bad frame 0x%X: %s", msg.arbitration_id, exc)
        except can.CanError as exc:
            if not self._stop.is_set():
                log.error("sim bench: bus failed: %s", exc)
        finally:
            if self._thread is None:  # served in the caller's thread (a process)
                self._close()

    def send(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self.bus.send(can.Message(arbitration_id=can_id, is_extended_id=False, data=data,
                                  is_remote_frame=remote))
        self.counts["tx"] += 1

    # -- the plant ---------------------------------------------------------------------------
    def reset(self) -> None:
        """A new run: a fresh plant at its initial state (only if the plant moved since the
        last reset, so each drive of the bench may ask for it); the localisation node
        announces itself and the initial pose either way."""
        if self.stepped or self.m is None:
            try:
                if self._plant_started:
                    self.plant.shutdown()
                    self.plant = self._factory()
                self._plant_started = True
                self._pf = {}
                self.m = self.plant.start()
                self.plant_error = None
            except Exception as exc:
                log.error("sim bench: plant start failed: %s", exc)
                self.plant_error = f"plant start failed: {exc}"
                self.m = None
                return
        self.steps = 0
        self.stepped = False
        self._last_step_ns = time.perf_counter_ns()
        for fn in self.on_reset:
            fn()
        if self.loc_node_id is not None:
            self._loc_heartbeat(time.monotonic())
            self.send_pose(0)

    def step_h(self, nominal_s: float) -> float:
        """The step of this cycle: ``nominal_s`` in lockstep, the wall time since the last step
        (at most ``max_wall_step_s``) in wall mode."""
        if self.mode == "lockstep":
            return nominal_s
        now = time.perf_counter_ns()
        h = (now - self._last_step_ns) * 1e-9
        self._last_step_ns = now
        if h > self.max_wall_step_s:
            self.counts["clamped_steps"] += 1
            h = self.max_wall_step_s
        return h

    def step(self, tau_left_nm: float, tau_right_nm: float, h_s: float) -> Measurement | None:
        """One plant step with the wheel torques (the paper's convention); None on a plant error."""
        if self.plant_error is not None or self.m is None:
            return None
        try:
            m = self.plant.exchange(tau_left_nm, tau_right_nm, h_s)
            if not all(math.isfinite(v) for v in m):
                raise ValueError(f"non-finite measurement {tuple(m)}")
        except Exception as exc:
            log.error("sim bench: plant step failed: %s", exc)
            self.plant_error = f"plant step failed: {exc}"  # the drives say so first (EMCY...)
            return None
        #: the measurement before this step (the drives integrate their positions over it)
        self.m_prev = self.m
        self.m = m
        self.steps += 1
        self.stepped = True
        self.counts["steps"] += 1
        return m

    # -- the localisation node (simulation only) ---------------------------------------------
    def send_pose(self, counter: int) -> None:
        if self.loc_node_id is None or self.m is None:
            return
        m = self.m
        xy, th = encode_pose(m.x_m, m.y_m, m.theta_rad, counter + self._pose_c0)
        self.send(self._pose_ids[0], xy)
        self.send(self._pose_ids[1], th)

    def _loc_heartbeat(self, _now: float) -> float | None:
        if self._loc_hb_kind == "none":
            return None
        if self._loc_hb_kind == "canopen":
            self.send(self._loc_hb_id, bytes([NMT_OPERATIONAL]))
            return self._loc_hb_period
        flags = FAULT_PLANT if self.plant_error else 0
        self.send(self._loc_hb_id, encode_localisation_heartbeat(
            NMT_OPERATIONAL, flags, channel_mask(self.plant.plant_channels)))
        return self._loc_hb_period

    def _on_plant_fault(self, msg: can.Message) -> None:
        d = decode_plant_fault(msg.arbitration_id & 0x780, msg.data)
        offered = self.plant.plant_channels
        for ch, v in d.items():
            if ch in offered and self._pf.get(ch) != v:
                self.plant.set_plant_input(ch, v)
                self._pf[ch] = v

    def stats(self) -> dict[str, int]:
        return dict(self.counts)


__all__ = ["SimBench"]


class OnBench:
    """The node interface the link expects, for simulated drives living on a
    :class:`SimBench` (``self.bench``): its thread, its stop, its plant and counts."""

    def __init__(self, plant_factory: Callable[[], Link], cfg: Any, *,
                 interface: str = "virtual", channel: str = "vcan0", bitrate: int | None = None,
                 mode: str = "lockstep", bus: can.BusABC | None = None, dt_s: float = 1e-3):
        """``self.cfg`` and ``self.bench`` for a real-drive config (its pose source: a
        simulated localisation node with ``pose.source = "can"``; its ``sim`` section), then
        the profile's own simulated drives on it (:meth:`add_drives`)."""
        self.cfg = cfg
        loc = cfg.pose.localisation_node_id if cfg.pose.source == "can" else None
        self.bench = SimBench(plant_factory, loc_node_id=loc,
                              heartbeat_period_s=cfg.sim.heartbeat_period_ms / 1000.0,
                              loc_heartbeat=cfg.sim.localisation_heartbeat,
                              pose_counter_start=cfg.sim.pose_counter_start,
                              interface=interface, channel=channel, bitrate=bitrate, mode=mode, bus=bus)
        self.add_drives(cfg, mode, dt_s)

    def add_drives(self, cfg: Any, mode: str, dt_s: float) -> None:
        """The profile's simulated drives on ``self.bench`` (``dt_s``: the lockstep step)."""
        raise NotImplementedError

    def start_thread(self):
        self.bench.start_thread()
        return self

    def request_stop(self) -> None:
        self.bench.request_stop()

    def serve(self, duration_s: float | None = None) -> None:
        self.bench.serve(duration_s)

    def stop(self) -> None:
        self.bench.stop()

    @property
    def plant(self) -> Any:
        return self.bench.plant

    def stats(self) -> dict[str, int]:
        return self.bench.stats()


class DriveOnBench:
    """One simulated drive (one wheel) of an :class:`OnBench` group: its group and bench,
    its wheel and node id, and how it is told to misbehave (``sim.misbehave``)."""

    def __init__(self, group: OnBench, wheel: Any, misbehave: str | None):
        self.group = group
        self.bench = group.bench
        self.wheel = wheel
        self.id = wheel.node_id
        self.kind, self.after = parse_misbehaviour(misbehave)
