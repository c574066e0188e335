"""zenoh bridge: the controller end of the seam (:class:`ZenohLink`, registry name ``zenoh``).

Lockstep cycle (virtual time): the link publishes ``SYNC(seq, dt, tau_l, tau_r, faults)``
on ``wmr/<robot>/sync``; the node's subscriber callback steps its plant by ``dt`` and
publishes ``STATE(seq, measurement)`` on ``wmr/<robot>/state``; the link's callback wakes
the waiting ``exchange``. Publish/subscribe with callbacks was measured faster than a
query/reply (``session.get``) round trip here (see docs/zenoh.md), and the plant-side
inputs ride inside the SYNC, so they are ordered before the step by construction.
Wall: CMD out, the node runs on its own clock, the freshest STATE is taken from a ring.
"""

from __future__ import annotations

import math
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from wmr_hil.exceptions import ConfigError, LinkTimeoutError, PlantError
from wmr_hil.seam.link import ConfigKind, Link
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.control.signals import Measurement

from .check import check_link_config
from .connect import NodeConnection
from .node import ZenohPlantNode
from .process import stop_process
from .wire import (MODE_IDS, SESSION_SLICE, T_ERROR, T_STATE, Keys,
                   MalformedPayload, decode, encode_cmd, encode_start, encode_stop, encode_sync,
                   new_session, session_bytes, state_measurement, state_seq)

#: a wall-clock STATE more than this far ahead of the last one is refused, not adopted
STATE_SEQ_WINDOW = 100_000


class ZenohLink(NodeConnection, Link):
    """The controller end over zenoh. ``node`` says who runs the plant node:

    - ``process`` (default): this link spawns ``python -m wmr_hil.bridges.zenoh node`` on a free
      loopback port and waits until it answers; stops it (by PID) at shutdown;
    - ``thread``: same, on a thread of this process (quick tests);
    - ``external``: connect to a node already running (``session_config``/``endpoint``).
    """

    #: ``wmr-hil validate`` on a link config (through the link registry)
    check_config = staticmethod(check_link_config)
    config_kinds = (ConfigKind("zenoh session config", "a zenoh session config (.json5)",
                               suffixes=(".json5",), rank=10),
                    ConfigKind("zenoh key table", "a zenoh key table ([keys], [wire])",
                               all_of=frozenset(("keys", "wire")), rank=40))
    #: the transport settings (--link-config) are the zenoh session file
    cli_options = {"plant_config": "plant_config", "link_config": "session_config"}
    node_cli = "wmr_hil.bridges.zenoh.cli:register_cli"

    name = "zenoh"

    def __init__(self, robot: RobotParams | None = None, initial: InitialState | None = None,
                 dt_s: float = 1e-3, plant_config: Any = None, mode: str = "lockstep",
                 node: str = "process", plant: str = "fmu",
                 session_config: str | Path | None = None, robot_id: str = "wmr1",
                 connect_timeout_s: float = 10.0, exchange_timeout_s: float = 1.0,
                 endpoint: str | None = None, rk4_step_s: float = 1e-3):
        problems = []
        if mode not in MODE_IDS:
            problems.append(f"mode: must be 'lockstep' or 'wall', got {mode!r}")
        if node not in ("process", "thread", "external"):
            problems.append(f"node: must be 'process', 'thread' or 'external', got {node!r}")
        if plant not in ("fmu", "reference"):
            problems.append(f"plant: must be 'fmu' or 'reference', got {plant!r}")
        elif plant_config is not None and (node == "external" or plant != "fmu"):
            problems.append(f"plant_config: {plant_config!s}: the plant node "
                            + ("is external (not started by this link)" if node == "external"
                               else f"serves the '{plant}' plant")
                            + ", so the plant file would do nothing")
        for fname, val in (("dt_s", dt_s), ("connect_timeout_s", connect_timeout_s),
                           ("exchange_timeout_s", exchange_timeout_s)):
            if not (isinstance(val, (int, float)) and val > 0 and math.isfinite(val)):
                problems.append(f"{fname}: must be a finite number > 0, got {val!r}")
        if problems:
            raise ConfigError(problems, source="zenoh link")
        self.robot = robot or RobotParams()
        self.initial = initial or InitialState()
        self.dt_s = float(dt_s)
        self.time_mode = mode
        self.node_kind = node
        self.plant_kind = plant
        self.keys = Keys(robot_id)
        self.connect_timeout_s = float(connect_timeout_s)
        self.exchange_timeout_s = float(exchange_timeout_s)
        self._session_config_path = session_config
        # counters
        self._seq = 0
        self.tx_count = 0
        self.rx_count = 0
        self.rx_monotonic_ns = 0
        self.lost = 0
        self.malformed = 0
        self.stale = 0
        self.zero_commands = 0
        #: STATE/ERROR of another session (another node on the same keys, an injector)
        self.foreign = 0
        #: wall-clock STATE sequence numbers too far ahead to be the node's next
        self.seq_refused = 0
        #: this link's session id: in every message it sends, required in every answer
        self.session_id = new_session()
        self._sess = session_bytes(self.session_id)
        self._last_rx_seq: int | None = None
        self._last_cmd_sent = -1
        self._pending: dict[str, float] = {}
        self._expect = -1
        self._reply: Any = None
        self._ready = threading.Lock()
        self._ready.acquire()
        self._meas: Measurement | None = None
        self.session: zenoh.Session | None = None
        self._proc: subprocess.Popen | None = None
        self._node: ZenohPlantNode | None = None
        self._stderr = None
        self.node_info: dict[str, Any] = {}
        #: the node's counters read at shutdown (None if the node was gone)
        self.final_node_stats: dict[str, int] | None = None
        try:
            self._connect(plant_config, endpoint, rk4_step_s)
        except BaseException:
            self._shutdown()
            raise

    # the seam --------------------------------------------------------------------
    def _on_state(self, sample: zenoh.Sample) -> None:
        """Lockstep: a STATE (or ERROR) answering the SYNC we wait for. Runs on zenoh's
        receive thread: the expected STATE is handed over as bytes (decoded by the waiting
        thread), so this thread holds the interpreter as briefly as it can."""
        buf = sample.payload.to_bytes()
        exp = self._expect
        if exp >= 0 and state_seq(buf, self._sess) == exp:
            self._reply = buf
            self._expect = -1
            try:
                self._ready.release()
            except RuntimeError:
                pass
            return
        got = self._answer(buf)
        if got is None:
            return
        typ, seq, body = got
        if seq != self._expect:
            self.stale += 1
            return
        self._reply = body if typ == T_STATE else PlantError(f"plant node: {body}")
        self._expect = -1
        try:
            self._ready.release()
        except RuntimeError:
            pass

    def _answer(self, buf: bytes) -> tuple[int, int, Any] | None:
        """A payload on the state key decoded as an answer to this link: ``(type, seq,
        body)``, or None (counted) when malformed, not a STATE/ERROR, or another
        session's (another node, an injector)."""
        try:
            typ, seq, body = decode(buf)
        except MalformedPayload:
            self.malformed += 1
            return None
        if typ not in (T_STATE, T_ERROR):
            self.malformed += 1
            return None
        if buf[SESSION_SLICE] != self._sess:  # not an answer to this link
            self.foreign += 1
            return None
        return typ, seq, body

    def _await_reply(self, seq: int, what: str, timeout_s: float, t_s: float | None) -> Measurement:
        ok = self._ready.acquire(timeout=min(0.05, timeout_s))
        if not ok:
            deadline = time.monotonic() + timeout_s - 0.05
            while not ok:
                gone = self._node_gone()
                if gone or time.monotonic() > deadline:
                    self._expect = -1
                    raise LinkTimeoutError(
                        f"zenoh: no STATE for {what} #{seq} from plant node '{self.keys.robot_id}' "
                        f"within {timeout_s} s{gone}"
                        + ("" if t_s is None else f" (at t = {t_s:.6f} s)"))
                ok = self._ready.acquire(timeout=0.05)
        r = self._reply
        self._reply = None
        self.rx_count += 1
        self.rx_monotonic_ns = time.monotonic_ns()
        if r.__class__ is bytes:
            r = state_measurement(r)
        elif isinstance(r, Exception):
            raise r
        self._last_rx_seq = seq
        return r

    def _node_gone(self) -> str:
        if self._proc is not None and self._proc.poll() is not None:
            return f"; the node process (pid {self._proc.pid}) exited with code {self._proc.returncode}"
        if not self._pub_sync.matching_status.matching:
            return "; the plant node is no longer connected"
        return ""

    def start(self) -> Measurement:
        self._seq = 0
        self._last_rx_seq = None
        if self.time_mode == "lockstep":
            self._expect = 0
            self._pub_sync.put(encode_start(0, "lockstep", self.dt_s, self.session_id))
            self._meas = self._await_reply(0, "START", self.connect_timeout_s, None)
            return self._meas
        # wall: drop anything queued, start the node's clock, wait for its first STATE
        while self._sub_state.try_recv() is not None:
            pass
        self._pub_sync.put(encode_start(0, "wall", self.dt_s, self.session_id))
        deadline = time.monotonic() + self.connect_timeout_s
        while self._meas is None or self._last_rx_seq is None:
            self._drain()
            if self._last_rx_seq is not None:
                break
            if time.monotonic() > deadline:
                raise LinkTimeoutError(f"zenoh: wall-clock plant node '{self.keys.robot_id}' sent "
                                       f"no STATE within {self.connect_timeout_s} s of START")
            time.sleep(0.0005)
        return self._meas

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        self._seq += 1
        seq = self._seq
        if self.time_mode == "lockstep":
            self._ready.acquire(blocking=False)  # clear a reply that came after a timeout
            self._expect = seq
            pending = self._pending
            if pending:
                payload = encode_sync(seq, dt_s, tau_left_nm, tau_right_nm, list(pending.items()),
                                      self.session_id)
                pending.clear()
            else:
                payload = encode_sync(seq, dt_s, tau_left_nm, tau_right_nm, (), self.session_id)
            self._pub_sync.put(payload)
            self.tx_count += 1
            r = self._await_reply(seq, "SYNC", self.exchange_timeout_s,
                                  self._meas.t_s if self._meas else None)
            self._meas = r
            return r
        if self._pending:
            self._pub_cmd.put(encode_cmd(seq, tau_left_nm, tau_right_nm, list(self._pending.items()),
                                         self.session_id))
            self._pending.clear()
        else:
            self._pub_cmd.put(encode_cmd(seq, tau_left_nm, tau_right_nm, (), self.session_id))
        self.tx_count += 1
        self._last_cmd_sent = seq
        self._drain()
        return self._meas

    def _drain(self) -> None:
        """Wall: take every queued STATE, count gaps, keep the freshest."""
        h = self._sub_state.try_recv
        latest = None
        last = self._last_rx_seq
        sess = self._sess
        while True:
            smp = h()
            if smp is None:
                break
            buf = smp.payload.to_bytes()
            seq = state_seq(buf, sess)
            if seq >= 0:
                m = None
            else:
                got = self._answer(buf)
                if got is None:
                    continue
                typ, seq, m = got
                if typ == T_ERROR:
                    raise PlantError(f"plant node: {m}")
            if last is not None:
                if seq <= last:
                    self.stale += 1
                    continue
                if seq > last + STATE_SEQ_WINDOW:  # refused at once, never adopted
                    self.seq_refused += 1
                    continue
                if seq > last + 1:
                    self.lost += seq - last - 1
            last = seq
            latest = buf if m is None else m
            self.rx_count += 1
        if latest is not None:
            self._last_rx_seq = last
            self._meas = state_measurement(latest) if isinstance(latest, bytes) else latest
            self.rx_monotonic_ns = time.monotonic_ns()

    def plant_time_s(self) -> float | None:
        """Wall clock: the node's plant time of the freshest STATE (s since START), for the
        loop's plant-lag supervision (a node that overruns falls behind the wall clock)."""
        m = self._meas
        return m.t_s if self.time_mode == "wall" and m is not None else None

    def set_plant_input(self, channel: str, value: float) -> None:
        if channel not in self.plant_channels:
            super().set_plant_input(channel, value)
        # rides in the next SYNC (lockstep) or CMD (wall): ordered with the step it is for,
        # one message per tick. wmr/<robot>/plant/faults is for other injectors.
        self._pending[channel] = float(value)

    def plant_input_setter(self, channel: str):
        if channel not in self.plant_channels:
            super().set_plant_input(channel, 0.0)  # raises UnsupportedChannelError
        pending = self._pending

        def setter(value: float) -> None:
            pending[channel] = float(value)
        return setter

    def command_zero(self) -> None:
        if self.session is None or self.session.is_closed():
            return
        self._seq += 1
        self._pub_cmd.put(encode_cmd(self._seq, 0.0, 0.0, (), self.session_id))
        self._last_cmd_sent = self._seq
        self.zero_commands += 1

    def describe(self) -> dict[str, Any]:
        """The plant node and what it serves, as its info queryable reports it (the FMU: path,
        model name, FMI version, GUID / instantiation token); an external node says it itself."""
        info = self.node_info
        d: dict[str, Any] = {"link": self.name, "mode": self.time_mode, "node": self.node_kind,
                             "robot_id": self.keys.robot_id, "served_plant": info.get("plant")}
        d.update({k: info[k] for k in ("mapping", "fmu") if k in info})
        if self.node_kind == "external":
            d["plant_note"] = "as the external node reports it (its info queryable)"
        return d

    def stats(self) -> dict[str, Any]:
        return {"mode": self.time_mode, "tx": self.tx_count, "rx": self.rx_count,
                "lost": self.lost, "malformed": self.malformed, "stale": self.stale,
                "foreign": self.foreign, "seq_refused": self.seq_refused,
                "last_rx_seq": self._last_rx_seq, "rx_monotonic_ns": self.rx_monotonic_ns,
                "zero_commands": self.zero_commands}

    def _shutdown(self) -> None:
        s = self.session
        if s is not None and not s.is_closed():
            try:
                # the node's counters at the end of the run (after our last command), then STOP
                # (a query may overtake the last puts: ask until the node saw our last CMD)
                deadline = time.monotonic() + 1.0
                while self._pub_sync.matching_status.matching:
                    st = self.node_stats(timeout_s=1.0)
                    self.final_node_stats = st
                    if (st.get("last_cmd_seq") or -1) >= self._last_cmd_sent or time.monotonic() > deadline:
                        break
            except Exception:
                pass
            try:
                self._pub_sync.put(encode_stop(self._seq + 1, self.session_id))
            except Exception:
                pass
        if self._node is not None:
            self._node.stop()
            self._node = None
        if self._proc is not None:
            stop_process(self._proc)
        if s is not None:
            try:
                s.close()
            except Exception:
                pass
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None

    @property
    def node_pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None
