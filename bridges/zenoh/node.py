"""zenoh bridge: the plant end, a simulated motor-driver node serving a plant link.

:class:`ZenohPlantNode` serves ``wmr_hil.bridges.fmu.FmuLink`` or ``wmr_hil.seam.reference.ReferencePlantLink``
as its own process (``python -m wmr_hil.bridges.zenoh node ...`` / ``wmr-hil bridge zenoh``)
or on a thread for quick tests; its handlers run on zenoh's callback threads.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import zenoh

from wmr_hil.exceptions import ConfigError, LinkInitializationError
from wmr_hil.seam.link import Link
from wmr_hil.control.params import InitialState, RobotParams

from .session import _endpoints, close_session, open_session, session_config
from .wire import (PROTOCOL_VERSION, SESSION_SLICE, T_CMD, T_FAULTS, T_START, T_STOP, T_SYNC,
                   Keys, MalformedPayload, decode, encode_error, encode_state, session_of)

#: an owner silent this long [s] no longer holds the node: a new START may take it
OWNER_TIMEOUT_S = 2.0
#: a wall-clock CMD more than this far ahead of the last one is refused, not adopted
CMD_SEQ_WINDOW = 1000


def make_plant(kind: str, robot: RobotParams, initial: InitialState, plant_config: Any = None,
               rk4_step_s: float = 1e-3) -> Link:
    """The plant link a node serves: ``fmu`` (wmr_hil.bridges.fmu.FmuLink) or ``reference``."""
    if kind == "reference":
        from wmr_hil.seam.reference import ReferencePlantLink
        return ReferencePlantLink(robot, initial, rk4_step_s=rk4_step_s)
    if kind == "fmu":
        try:
            from ..fmu import FmuLink
        except ImportError as exc:
            raise LinkInitializationError(f"zenoh node: plant 'fmu' needs wmr_hil.bridges.fmu.FmuLink: {exc}") from exc
        return FmuLink(robot, initial, plant_config=plant_config, rk4_step_s=rk4_step_s)
    raise ConfigError(f"plant: must be 'fmu' or 'reference', got {kind!r}")


class ZenohPlantNode:
    """A simulated motor-driver node serving a plant over zenoh (the plant end).

    Lockstep: each SYNC steps the plant by its ``dt`` and is answered by a STATE with the
    SYNC's sequence number. Wall: after START(wall, dt) the node runs the plant on its own
    clock (absolute deadlines every ``dt``), holding the latest CMD, and publishes a STATE
    every step with consecutive sequence numbers. Malformed payloads are counted, ignored.

    Authority: the session id of the START that opened the session makes its link the
    owner. START, STOP, SYNC and CMD from any other session are counted (``foreign``) and
    ignored (a START gets an ERROR back, to its own session, saying the node is busy),
    until the owner sends STOP or has been silent for :data:`OWNER_TIMEOUT_S`. A SYNC
    whose sequence number is not the next one is refused at once (``seq_refused``): never
    adopted, never waited for. Every STATE and ERROR carries the owner's session id.
    """

    def __init__(self, robot: RobotParams | None = None, initial: InitialState | None = None, *,
                 robot_id: str = "wmr1", plant: str = "fmu", plant_config: Any = None,
                 rk4_step_s: float = 1e-3, session_config_path: str | Path | None = None,
                 listen: list[str] | None = None, connect: list[str] | None = None):
        self.robot = robot or RobotParams()
        self.initial = initial or InitialState()
        self.keys = Keys(robot_id)
        self.plant_kind = plant
        self.plant_config = plant_config
        self.rk4_step_s = rk4_step_s
        self._cfg = session_config(session_config_path, listen=listen, connect=connect)
        self.listen = _endpoints(self._cfg, "listen")
        # fail early on a bad plant, and learn its channels
        probe = make_plant(plant, self.robot, self.initial, plant_config, rk4_step_s)
        self.plant_channels = sorted(probe.plant_channels)
        #: what it serves (the FMU: path, model name, FMI version, GUID / token), in its info
        self.served = {k: v for k, v in probe.describe().items() if k in ("mapping", "fmu")}
        probe.shutdown()
        self._plant: Link | None = None
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self.mode: str | None = None
        self.dt_s = 0.0
        self.tau = (0.0, 0.0)
        self.last_cmd_seq: int | None = None
        self.stats: dict[str, int] = {
            "rx": 0, "malformed": 0, "start": 0, "sync": 0, "cmd": 0, "cmd_lost": 0,
            "zero_cmds": 0, "nonfinite_cmds": 0, "faults": 0, "stale_sync": 0,
            "sync_before_start": 0, "states_sent": 0, "overruns": 0, "late_steps": 0, "plant_errors": 0,
            "foreign": 0, "seq_refused": 0, "cmd_stale": 0,
        }
        #: the session id of the link that opened the session (None: no session)
        self.owner: int | None = None
        self._owner_bytes = b""
        self._owner_seen = 0.0
        self._last_sync_seq = -1
        self._state_seq = 0
        self.session: zenoh.Session | None = None
        self._thread: threading.Thread | None = None

    # lifecycle ---------------------------------------------------------------
    def open(self) -> "ZenohPlantNode":
        s = self.session = open_session(self._cfg, "plant node")
        k = self.keys
        self._pub_state = s.declare_publisher(k.state, express=True,
                                              congestion_control=zenoh.CongestionControl.BLOCK)
        self._pub_pong = s.declare_publisher(k.pong, express=True)
        # subscribers first, the info queryable last: a link that sees the queryable
        # has also seen the subscribers (declarations travel in order on one transport)
        self._subs = [
            s.declare_subscriber(k.sync, self._on_sync),
            s.declare_subscriber(k.cmd, self._on_cmd),
            s.declare_subscriber(k.faults, self._on_faults),
            s.declare_subscriber(k.ping, self._on_ping),
        ]
        self._info_q = s.declare_queryable(k.info, self._on_info)
        return self

    def _on_ping(self, sample: zenoh.Sample) -> None:
        self._pub_pong.put(sample.payload)  # raw echo: the transport's own round trip

    def info(self) -> dict[str, Any]:
        return {"version": PROTOCOL_VERSION, "robot_id": self.keys.robot_id,
                "plant": self.plant_kind, **self.served, "channels": self.plant_channels,
                "robot": asdict(self.robot), "initial": asdict(self.initial),
                "mode": self.mode, "pid": os.getpid(), "listen": self.listen,
                "stats": {**self.stats, "last_cmd_seq": self.last_cmd_seq}}

    def serve_forever(self, parent_pid: int | None = None, exit_on_stop: bool = False) -> None:
        """Serve until :meth:`stop` (or STOP with ``exit_on_stop``, or the parent dies)."""
        self._exit_on_stop = exit_on_stop
        self._parent_pid = parent_pid
        if self.session is None:
            self.open()
        try:
            while not self._stop.is_set():
                if self.mode == "wall" and self._plant is not None:
                    self._run_wall()
                    continue
                self._wake.wait(0.25)
                self._wake.clear()
                if parent_pid is not None and os.getppid() != parent_pid:
                    break  # orphaned: the link that started us is gone
        finally:
            self.close()

    def start_thread(self) -> threading.Thread:
        """Open the session here (so errors surface now) and serve on a daemon thread."""
        self.open()
        self._thread = threading.Thread(target=self.serve_forever, name="zenoh-plant-node",
                                        daemon=True)
        self._thread.start()
        return self._thread

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)

    def close(self) -> None:
        with self._lock:
            self._release_plant()
            close_session(self)

    # handlers (zenoh callback threads) ----------------------------------------
    def _bad(self) -> None:
        self.stats["malformed"] += 1

    def _on_sync(self, sample: zenoh.Sample) -> None:
        self.stats["rx"] += 1
        buf = sample.payload.to_bytes()
        try:
            typ, seq, body = decode(buf)
        except MalformedPayload:
            return self._bad()
        if typ not in (T_START, T_SYNC, T_STOP):
            return self._bad()  # not a message of this key
        with self._lock:
            if typ == T_START:
                self._claim(seq, session_of(buf), body)
                return
            if buf[SESSION_SLICE] != self._owner_bytes:  # not the session's own link
                self.stats["foreign"] += 1
                return
            self._owner_seen = time.monotonic()
            if typ == T_SYNC:
                self._sync(seq, body)
            else:  # STOP: the session ends, the node is free
                self._halt()
                self.owner, self._owner_bytes = None, b""
                if getattr(self, "_exit_on_stop", False):
                    self._stop.set()
                    self._wake.set()

    def _claim(self, seq: int, session: int, body: tuple) -> None:
        """A START: from the owner, or with no owner (or a silent one), it opens the session."""
        if (self.owner is not None and session != self.owner
                and time.monotonic() - self._owner_seen < OWNER_TIMEOUT_S):
            self.stats["foreign"] += 1
            self._pub_state.put(encode_error(
                seq, f"plant node '{self.keys.robot_id}' is serving another controller's "
                     "session; START refused", session))
            return
        if not session:
            return self._bad()  # a START must name its session
        self.owner, self._owner_bytes = session, session.to_bytes(8, "little")
        self._owner_seen = time.monotonic()
        self._start(seq, *body)

    def _start(self, seq: int, mode: str, dt_s: float) -> None:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            return self._bad()
        self._halt()
        self.stats["start"] += 1
        try:
            self._plant = make_plant(self.plant_kind, self.robot, self.initial,
                                     self.plant_config, self.rk4_step_s)
            m = self._plant.start()
            # per-channel setters resolved once (a SYNC carries the channels every tick)
            self._setters = {c: self._plant.plant_input_setter(c)
                             for c in self._plant.plant_channels}
        except Exception as exc:  # reported to the link, which raises it
            self.stats["plant_errors"] += 1
            self._pub_state.put(encode_error(seq, f"plant start failed: {exc}", self.owner or 0))
            return
        self.tau = (0.0, 0.0)
        self.dt_s = dt_s
        self.mode = mode
        self._last_sync_seq = seq
        self._state_seq = seq
        self.last_cmd_seq = None
        self._pub_state.put(encode_state(seq, m, self.owner))
        self.stats["states_sent"] += 1
        self._wake.set()

    def _halt(self) -> None:
        self.mode = None
        self._release_plant()

    def _release_plant(self) -> None:
        if self._plant is not None:
            try:
                self._plant.shutdown()
            finally:
                self._plant = None

    def _sync(self, seq: int, body: tuple) -> None:
        st = self.stats
        if self._plant is None or self.mode != "lockstep":
            st["sync_before_start"] += 1
            return
        if seq <= self._last_sync_seq:
            st["stale_sync"] += 1
            return
        if seq != self._last_sync_seq + 1:  # far from the expected one: refused at once
            st["seq_refused"] += 1
            self._pub_state.put(encode_error(
                seq, f"SYNC #{seq} refused: the next is #{self._last_sync_seq + 1}", self.owner))
            return
        dt, tl, tr, faults = body
        if not (dt > 0 and math.isfinite(dt)):
            return self._bad()
        if not (math.isfinite(tl) and math.isfinite(tr)):
            st["nonfinite_cmds"] += 1
            tl = tr = 0.0  # a drive brakes on a NaN command
        st["sync"] += 1
        self._last_sync_seq = seq
        try:
            if faults:
                setters = self._setters
                for ch, val in faults:
                    f = setters.get(ch)
                    if f is None:  # not the plant's: it raises with its own message
                        self._plant.set_plant_input(ch, val)
                    else:
                        f(val)
            m = self._plant.exchange(tl, tr, dt)
        except Exception as exc:
            st["plant_errors"] += 1
            self._pub_state.put(encode_error(seq, f"{type(exc).__name__}: {exc}", self.owner))
            return
        self._pub_state.put(encode_state(seq, m, self.owner))
        st["states_sent"] += 1

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        st = self.stats
        st["rx"] += 1
        buf = sample.payload.to_bytes()
        try:
            typ, seq, body = decode(buf)
        except MalformedPayload:
            return self._bad()
        if typ != T_CMD:
            return self._bad()
        if buf[SESSION_SLICE] != self._owner_bytes:  # torques only from the session's link
            st["foreign"] += 1
            return
        last = self.last_cmd_seq
        if last is not None and seq <= last:
            st["cmd_stale"] += 1  # older than what the drive holds: never applied
            return
        if last is not None and seq > last + CMD_SEQ_WINDOW:
            st["seq_refused"] += 1
            return
        self._owner_seen = time.monotonic()
        tl, tr, faults = body
        if faults:
            with self._lock:
                if self._plant is not None:
                    try:
                        for ch, val in faults:
                            self._plant.set_plant_input(ch, val)
                    except Exception:
                        st["plant_errors"] += 1
        if not (math.isfinite(tl) and math.isfinite(tr)):
            st["nonfinite_cmds"] += 1
            tl = tr = 0.0
        if last is not None and seq > last + 1:
            st["cmd_lost"] += seq - last - 1
        self.last_cmd_seq = seq
        st["cmd"] += 1
        if tl == 0.0 and tr == 0.0:
            st["zero_cmds"] += 1
        self.tau = (tl, tr)

    def _on_faults(self, sample: zenoh.Sample) -> None:
        self.stats["rx"] += 1
        try:
            typ, seq, body = decode(sample.payload.to_bytes())
        except MalformedPayload:
            return self._bad()
        if typ != T_FAULTS:
            return self._bad()
        with self._lock:
            if self._plant is None:
                return
            try:
                for ch, val in body:
                    self._plant.set_plant_input(ch, val)
            except Exception:
                self.stats["plant_errors"] += 1
                return
        self.stats["faults"] += 1

    def _on_info(self, query: zenoh.Query) -> None:
        query.reply(self.keys.info, json.dumps(self.info()), encoding="application/json")

    # wall clock ----------------------------------------------------------------
    def _run_wall(self) -> None:
        """Step the plant every ``dt`` on absolute deadlines until the mode changes."""
        period_ns = int(round(self.dt_s * 1e9))
        max_behind_ns = max(period_ns * 100, 100_000_000)
        mono, sleep = time.monotonic_ns, time.sleep
        deadline = mono()
        st = self.stats
        pub = self._pub_state
        owner = self.owner or 0  # the session this wall-clock run serves
        parent = getattr(self, "_parent_pid", None)
        k = 0
        while self.mode == "wall" and not self._stop.is_set():
            k += 1
            if parent is not None and not k & 1023 and os.getppid() != parent:
                self._stop.set()
                break
            deadline += period_ns
            delay = deadline - mono()
            if delay > 0:
                sleep(delay * 1e-9)
            elif delay < -max_behind_ns:
                st["overruns"] += 1  # stalled too long: re-anchor (plant time falls behind)
                deadline = mono()
            elif delay < 0:
                st["late_steps"] += 1  # catch up: step now, plant time keeps up with wall time
            with self._lock:
                plant = self._plant
                if plant is None or self.mode != "wall":
                    break
                tl, tr = self.tau
                try:
                    m = plant.exchange(tl, tr, self.dt_s)
                except Exception as exc:
                    st["plant_errors"] += 1
                    pub.put(encode_error(self._state_seq + 1, f"{type(exc).__name__}: {exc}",
                                         self.owner or 0))
                    self._halt()
                    break
                self._state_seq += 1
                pub.put(encode_state(self._state_seq, m, owner))
                st["states_sent"] += 1
