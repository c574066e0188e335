"""HIL over eclipse-zenoh (1.x): both ends of one protocol, and a telemetry publisher.

- :class:`ZenohLink` (registry name ``zenoh``) is the controller end of the seam.
- :class:`ZenohPlantNode` is a simulated motor-driver node that serves a plant link
  (``bridges.fmu.FmuLink`` or ``wmr_hil.plant.ReferencePlantLink``); it runs as its own
  process (``python -m bridges.zenoh node ...`` / ``wmr-hil bridge zenoh ...``), or as a
  thread for quick tests.
- :class:`ZenohTelemetryPublisher` publishes a run's live state, decimated, as JSON.

Key expressions and the binary payload encoding are documented in ``docs/zenoh.md`` and
``configs/zenoh/keys.toml``. Every session is opened from ``configs/zenoh/session.json5``
(loopback only); multicast and gossip scouting are forced off whatever the file says.

Lockstep cycle (virtual time): the link publishes ``SYNC(seq, dt, tau_l, tau_r, faults)``
on ``wmr/<robot>/sync``; the node's subscriber callback steps its plant by ``dt`` and
publishes ``STATE(seq, measurement)`` on ``wmr/<robot>/state``; the link's callback wakes
the waiting ``exchange``. Publish/subscribe with callbacks was measured faster than a
query/reply (``session.get``) round trip here (see docs/zenoh.md), and the plant-side
inputs ride inside the SYNC, so they are ordered before the step by construction.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Iterable

import zenoh

from wmr_hil.exceptions import (ConfigError, LinkInitializationError, LinkOperationError,
                                LinkTimeoutError, PlantError, UnsupportedChannelError)
from wmr_hil.link import Link
from wmr_hil.params import InitialState, RobotParams
from wmr_hil.resources import config_path
from wmr_hil.signals import Measurement

DEFAULT_SESSION_CONFIG = config_path("zenoh", "session.json5")

# --------------------------------------------------------------------------- keys

#: Key-expression templates; ``{robot}`` is the robot id. Mirrored in configs/zenoh/keys.toml.
KEY_TEMPLATES: dict[str, str] = {
    "cmd": "wmr/{robot}/wheels/cmd",          # CMD   controller -> node (wall; zero torque)
    "state": "wmr/{robot}/state",             # STATE node -> controller (wheel speeds + pose)
    "sync": "wmr/{robot}/sync",               # START / SYNC / STOP controller -> node
    "faults": "wmr/{robot}/plant/faults",     # FAULTS controller -> node (wall mode)
    "info": "wmr/{robot}/plant/info",         # queryable: JSON description + counters
    "telemetry": "wmr/{robot}/telemetry",     # JSON, decimated, any link
    "ping": "wmr/{robot}/diag/ping",          # raw bytes, echoed by the node on pong
    "pong": "wmr/{robot}/diag/pong",
}

_BAD_ID_CHARS = set("/*$?#\\ ")


class Keys:
    """The key expressions of one robot."""

    __slots__ = ("robot_id", "cmd", "state", "sync", "faults", "info", "telemetry", "ping", "pong")

    def __init__(self, robot_id: str):
        if not isinstance(robot_id, str) or not robot_id or set(robot_id) & _BAD_ID_CHARS:
            raise ConfigError(f"robot_id: must be a non-empty key chunk without "
                              f"'/', '*', '$', '?', '#', '\\' or spaces, got {robot_id!r}")
        self.robot_id = robot_id
        for name, tmpl in KEY_TEMPLATES.items():
            setattr(self, name, tmpl.format(robot=robot_id))


# --------------------------------------------------------------------------- payloads

PROTOCOL_VERSION = 1

T_START, T_SYNC, T_CMD, T_STATE, T_FAULTS, T_STOP, T_ERROR = 1, 2, 3, 4, 5, 6, 7
TYPE_NAMES = {T_START: "START", T_SYNC: "SYNC", T_CMD: "CMD", T_STATE: "STATE",
              T_FAULTS: "FAULTS", T_STOP: "STOP", T_ERROR: "ERROR"}

#: Plant-side channel ids on the wire. Explicit, never derived from a tuple's order.
CHANNEL_IDS: dict[str, int] = {
    "delta_mass_kg": 0, "delta_inertia_kgm2": 1, "v_loss_frac": 2, "omega_loss_frac": 3,
}
CHANNEL_NAMES: dict[int, str] = {i: n for n, i in CHANNEL_IDS.items()}
MODE_IDS = {"lockstep": 0, "wall": 1}
MODE_NAMES = {i: n for n, i in MODE_IDS.items()}

# all little-endian, no padding; header = version u8, type u8, seq u64
_HDR = struct.Struct("<BBQ")
_START = struct.Struct("<BBQBd")            # mode u8, dt_s f64
_SYNC = struct.Struct("<BBQdddB")           # dt_s, tau_left_nm, tau_right_nm, n_inputs u8
_CMD = struct.Struct("<BBQdd")              # tau_left_nm, tau_right_nm [, n_inputs u8, items]
_STATE = struct.Struct("<BBQ8d")            # the 8 Measurement fields, in their order
_FAULTS = struct.Struct("<BBQB")            # n_inputs u8
_ITEM = struct.Struct("<Bd")                # channel id u8, value f64
_STATE_HEAD = bytes((PROTOCOL_VERSION, T_STATE))


class MalformedPayload(ValueError):
    """A payload that does not decode; counted and ignored by both ends."""


def _items(faults: Iterable[tuple[str, float]]) -> bytes:
    out = bytearray()
    for ch, val in faults:
        cid = CHANNEL_IDS.get(ch)
        if cid is None:
            raise UnsupportedChannelError(f"zenoh: plant channel '{ch}' has no wire id; "
                                          f"known: {', '.join(CHANNEL_IDS)}")
        out += _ITEM.pack(cid, float(val))
    return bytes(out)


def encode_start(seq: int, mode: str, dt_s: float) -> bytes:
    return _START.pack(PROTOCOL_VERSION, T_START, seq, MODE_IDS[mode], dt_s)


def encode_sync(seq: int, dt_s: float, tau_l: float, tau_r: float,
                faults: list[tuple[str, float]] | tuple = ()) -> bytes:
    if not faults:
        return _SYNC.pack(PROTOCOL_VERSION, T_SYNC, seq, dt_s, tau_l, tau_r, 0)
    return _SYNC.pack(PROTOCOL_VERSION, T_SYNC, seq, dt_s, tau_l, tau_r, len(faults)) + _items(faults)


def encode_cmd(seq: int, tau_l: float, tau_r: float,
               faults: list[tuple[str, float]] | tuple = ()) -> bytes:
    head = _CMD.pack(PROTOCOL_VERSION, T_CMD, seq, tau_l, tau_r)
    if not faults:
        return head
    return head + bytes((len(faults),)) + _items(faults)


def encode_state(seq: int, m: Measurement | tuple) -> bytes:
    return _STATE.pack(PROTOCOL_VERSION, T_STATE, seq, *m)


def encode_faults(seq: int, faults: list[tuple[str, float]]) -> bytes:
    return _FAULTS.pack(PROTOCOL_VERSION, T_FAULTS, seq, len(faults)) + _items(faults)


def encode_stop(seq: int) -> bytes:
    return _HDR.pack(PROTOCOL_VERSION, T_STOP, seq)


def encode_error(seq: int, message: str) -> bytes:
    return _HDR.pack(PROTOCOL_VERSION, T_ERROR, seq) + message.encode("utf-8", "replace")[:4000]


def _decode_items(buf: bytes, off: int, n: int) -> list[tuple[str, float]]:
    if len(buf) != off + n * _ITEM.size:
        raise MalformedPayload(f"{n} plant inputs need {off + n * _ITEM.size} bytes, got {len(buf)}")
    out = []
    for i in range(n):
        cid, val = _ITEM.unpack_from(buf, off + i * _ITEM.size)
        name = CHANNEL_NAMES.get(cid)
        if name is None:
            raise MalformedPayload(f"unknown plant channel id {cid}")
        out.append((name, val))
    return out


def decode(buf: bytes) -> tuple[int, int, Any]:
    """Decode any message -> ``(type, seq, body)``; raises :class:`MalformedPayload`."""
    if len(buf) < _HDR.size:
        raise MalformedPayload(f"payload of {len(buf)} bytes is shorter than the {_HDR.size}-byte header")
    ver, typ, seq = _HDR.unpack_from(buf)
    if ver != PROTOCOL_VERSION:
        raise MalformedPayload(f"protocol version {ver}, expected {PROTOCOL_VERSION}")
    n = len(buf)
    if typ == T_STATE:
        if n != _STATE.size:
            raise MalformedPayload(f"STATE must be {_STATE.size} bytes, got {n}")
        return typ, seq, Measurement(*_STATE.unpack(buf)[3:])
    if typ == T_SYNC:
        if n < _SYNC.size:
            raise MalformedPayload(f"SYNC must be >= {_SYNC.size} bytes, got {n}")
        _, _, _, dt, tl, tr, k = _SYNC.unpack_from(buf)
        return typ, seq, (dt, tl, tr, _decode_items(buf, _SYNC.size, k))
    if typ == T_CMD:
        if n == _CMD.size:
            return typ, seq, (*_CMD.unpack(buf)[3:], [])
        if n < _CMD.size + 1:
            raise MalformedPayload(f"CMD must be {_CMD.size} bytes, or more with plant inputs, got {n}")
        return typ, seq, (*_CMD.unpack_from(buf)[3:], _decode_items(buf, _CMD.size + 1, buf[_CMD.size]))
    if typ == T_FAULTS:
        if n < _FAULTS.size:
            raise MalformedPayload(f"FAULTS must be >= {_FAULTS.size} bytes, got {n}")
        return typ, seq, _decode_items(buf, _FAULTS.size, _FAULTS.unpack_from(buf)[3])
    if typ == T_START:
        if n != _START.size:
            raise MalformedPayload(f"START must be {_START.size} bytes, got {n}")
        _, _, _, mode, dt = _START.unpack(buf)
        if mode not in MODE_NAMES:
            raise MalformedPayload(f"START mode id {mode} unknown")
        return typ, seq, (MODE_NAMES[mode], dt)
    if typ == T_STOP:
        if n != _HDR.size:
            raise MalformedPayload(f"STOP must be {_HDR.size} bytes, got {n}")
        return typ, seq, None
    if typ == T_ERROR:
        return typ, seq, buf[_HDR.size:].decode("utf-8", "replace")
    raise MalformedPayload(f"unknown message type {typ}")


# --------------------------------------------------------------------------- sessions

def free_port() -> int:
    """A currently free TCP port on 127.0.0.1 (bind to port 0 and ask)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def loopback_endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{int(port)}"


def _is_loopback(ep: str) -> bool:
    return ep.startswith("tcp/127.0.0.1:") or ep.startswith("tcp/localhost:")


def session_config(path: str | Path | None = None, *, listen: list[str] | None = None,
                   connect: list[str] | None = None, connect_timeout_s: float | None = None,
                   require_loopback: bool | None = None) -> zenoh.Config:
    """Load a session config and fill in the endpoints for one role.

    ``listen``/``connect`` replace the file's endpoints when given. Multicast and gossip
    scouting are always switched off. With ``connect_timeout_s`` the session fails to open
    (instead of retrying in the background) when no connect endpoint answers in time.
    ``require_loopback`` (default: when the default file is used) refuses any endpoint
    other than ``tcp/127.0.0.1``.
    """
    p = Path(path) if path is not None else DEFAULT_SESSION_CONFIG
    if require_loopback is None:
        require_loopback = path is None or p.resolve() == DEFAULT_SESSION_CONFIG.resolve()
    if not p.is_file():
        raise LinkInitializationError(f"zenoh.session_config: no such file '{p}'")
    try:
        cfg = zenoh.Config.from_file(str(p))
        if listen is not None:
            cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
        if connect is not None:
            cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("scouting/gossip/enabled", "false")
        if connect_timeout_s is not None:
            cfg.insert_json5("connect/timeout_ms", str(max(1, int(connect_timeout_s * 1000))))
            cfg.insert_json5("connect/exit_on_failure", "true")
    except zenoh.ZError as exc:
        raise LinkInitializationError(f"zenoh.session_config '{p}': {exc}") from exc
    if require_loopback:
        eps = list(_endpoints(cfg, "listen")) + list(_endpoints(cfg, "connect"))
        bad = [e for e in eps if not _is_loopback(e)]
        if bad:
            raise LinkInitializationError(
                f"zenoh.session_config '{p}': endpoints {bad} are not loopback; the default "
                f"session is tcp/127.0.0.1 only (use an explicit deployment config for others)")
    return cfg


def _endpoints(cfg: zenoh.Config, section: str) -> list[str]:
    raw = json.loads(cfg.get_json(f"{section}/endpoints"))
    if isinstance(raw, dict):  # mode-dependent value
        return [e for v in raw.values() for e in v]
    return list(raw or [])


def open_session(cfg: zenoh.Config, what: str) -> zenoh.Session:
    try:
        return zenoh.open(cfg)
    except zenoh.ZError as exc:
        raise LinkInitializationError(f"zenoh: cannot open the {what} session "
                                      f"(connect {_endpoints(cfg, 'connect')}): {exc}") from exc


def _finite(x: Any) -> Any:
    """JSON-safe: non-finite floats become None."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    return x


# --------------------------------------------------------------------------- plant node

def make_plant(kind: str, robot: RobotParams, initial: InitialState, plant_config: Any = None,
               rk4_step_s: float = 1e-3) -> Link:
    """The plant link a node serves: ``fmu`` (bridges.fmu.FmuLink) or ``reference``."""
    if kind == "reference":
        from wmr_hil.plant import ReferencePlantLink
        return ReferencePlantLink(robot, initial, rk4_step_s=rk4_step_s)
    if kind == "fmu":
        try:
            from .fmu import FmuLink
        except ImportError as exc:
            raise LinkInitializationError(f"zenoh node: plant 'fmu' needs bridges.fmu.FmuLink: {exc}") from exc
        return FmuLink(robot, initial, plant_config=plant_config, rk4_step_s=rk4_step_s)
    raise ConfigError(f"plant: must be 'fmu' or 'reference', got {kind!r}")


class ZenohPlantNode:
    """A simulated motor-driver node serving a plant over zenoh (the plant end).

    Lockstep: each SYNC steps the plant by its ``dt`` and is answered by a STATE with the
    SYNC's sequence number. Wall: after START(wall, dt) the node runs the plant on its own
    clock (absolute deadlines every ``dt``), holding the latest CMD, and publishes a STATE
    every step with consecutive sequence numbers. Malformed payloads are counted, ignored.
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
        }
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
                "plant": self.plant_kind, "channels": self.plant_channels,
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
            if self._plant is not None:
                try:
                    self._plant.shutdown()
                finally:
                    self._plant = None
            if self.session is not None:
                try:
                    self.session.close()
                finally:
                    self.session = None

    # handlers (zenoh callback threads) ----------------------------------------
    def _bad(self) -> None:
        self.stats["malformed"] += 1

    def _on_sync(self, sample: zenoh.Sample) -> None:
        self.stats["rx"] += 1
        try:
            typ, seq, body = decode(sample.payload.to_bytes())
        except MalformedPayload:
            return self._bad()
        with self._lock:
            if typ == T_SYNC:
                self._sync(seq, body)
            elif typ == T_START:
                self._start(seq, *body)
            elif typ == T_STOP:
                self._halt()
                if getattr(self, "_exit_on_stop", False):
                    self._stop.set()
                    self._wake.set()
            else:
                self._bad()

    def _start(self, seq: int, mode: str, dt_s: float) -> None:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            return self._bad()
        self._halt()
        self.stats["start"] += 1
        try:
            self._plant = make_plant(self.plant_kind, self.robot, self.initial,
                                     self.plant_config, self.rk4_step_s)
            m = self._plant.start()
        except Exception as exc:  # reported to the link, which raises it
            self.stats["plant_errors"] += 1
            self._pub_state.put(encode_error(seq, f"plant start failed: {exc}"))
            return
        self.tau = (0.0, 0.0)
        self.dt_s = dt_s
        self.mode = mode
        self._last_sync_seq = seq
        self._state_seq = seq
        self.last_cmd_seq = None
        self._pub_state.put(encode_state(seq, m))
        self.stats["states_sent"] += 1
        self._wake.set()

    def _halt(self) -> None:
        self.mode = None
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
        dt, tl, tr, faults = body
        if not (dt > 0 and math.isfinite(dt)):
            return self._bad()
        if not (math.isfinite(tl) and math.isfinite(tr)):
            st["nonfinite_cmds"] += 1
            tl = tr = 0.0  # a drive brakes on a NaN command
        st["sync"] += 1
        self._last_sync_seq = seq
        try:
            for ch, val in faults:
                self._plant.set_plant_input(ch, val)
            m = self._plant.exchange(tl, tr, dt)
        except Exception as exc:
            st["plant_errors"] += 1
            self._pub_state.put(encode_error(seq, f"{type(exc).__name__}: {exc}"))
            return
        self._pub_state.put(encode_state(seq, m))
        st["states_sent"] += 1

    def _on_cmd(self, sample: zenoh.Sample) -> None:
        st = self.stats
        st["rx"] += 1
        try:
            typ, seq, body = decode(sample.payload.to_bytes())
        except MalformedPayload:
            return self._bad()
        if typ != T_CMD:
            return self._bad()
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
        last = self.last_cmd_seq
        if last is not None and seq > last + 1:
            st["cmd_lost"] += seq - last - 1
        if last is None or seq > last:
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
                    pub.put(encode_error(self._state_seq + 1, f"{type(exc).__name__}: {exc}"))
                    self._halt()
                    break
                self._state_seq += 1
                pub.put(encode_state(self._state_seq, m))
                st["states_sent"] += 1


# --------------------------------------------------------------------------- the link

class ZenohLink(Link):
    """The controller end over zenoh. ``node`` says who runs the plant node:

    - ``process`` (default): this link spawns ``python -m bridges.zenoh node`` on a free
      loopback port and waits until it answers; stops it (by PID) at shutdown;
    - ``thread``: same, on a thread of this process (quick tests);
    - ``external``: connect to a node already running (``session_config``/``endpoint``).
    """

    name = "zenoh"

    def __init__(self, robot: RobotParams | None = None, initial: InitialState | None = None,
                 dt_s: float = 1e-3, plant_config: Any = None, mode: str = "lockstep",
                 node: str = "process", plant: str = "fmu",
                 session_config: str | Path | None = None, robot_id: str = "wmr1",
                 connect_timeout_s: float = 10.0, exchange_timeout_s: float = 1.0,
                 endpoint: str | None = None, rk4_step_s: float = 1e-3, **_ignored: Any):
        problems = []
        if mode not in MODE_IDS:
            problems.append(f"mode: must be 'lockstep' or 'wall', got {mode!r}")
        if node not in ("process", "thread", "external"):
            problems.append(f"node: must be 'process', 'thread' or 'external', got {node!r}")
        if plant not in ("fmu", "reference"):
            problems.append(f"plant: must be 'fmu' or 'reference', got {plant!r}")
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

    # set-up ----------------------------------------------------------------------
    def _connect(self, plant_config: Any, endpoint: str | None, rk4_step_s: float) -> None:
        deadline = time.monotonic() + self.connect_timeout_s
        path = self._session_config_path
        if self.node_kind == "external":
            connect = [endpoint] if endpoint else None
            listen = [loopback_endpoint(free_port())] if path is None else None
        else:
            node_port = free_port()
            node_ep = loopback_endpoint(node_port)
            connect = [node_ep]
            listen = [loopback_endpoint(free_port())]
            if self.node_kind == "thread":
                self._node = ZenohPlantNode(
                    self.robot, self.initial, robot_id=self.keys.robot_id, plant=self.plant_kind,
                    plant_config=plant_config, rk4_step_s=rk4_step_s,
                    session_config_path=path, listen=[node_ep], connect=[])
                self._node.start_thread()
            else:
                self._spawn(node_ep, plant_config, rk4_step_s, deadline)
        remaining = max(0.05, deadline - time.monotonic())
        cfg = session_config(path, listen=listen, connect=connect, connect_timeout_s=remaining)
        self.connect_endpoints = _endpoints(cfg, "connect")
        self.listen_endpoints = _endpoints(cfg, "listen")
        s = self.session = open_session(cfg, "controller-end link")
        k = self.keys
        if self.time_mode == "lockstep":
            self._sub_state = s.declare_subscriber(k.state, self._on_state)
        else:
            self._sub_state = s.declare_subscriber(k.state, zenoh.handlers.RingChannel(4096))
        self._pub_sync = s.declare_publisher(k.sync, express=True,
                                             congestion_control=zenoh.CongestionControl.BLOCK)
        self._pub_cmd = s.declare_publisher(k.cmd, express=True,
                                            congestion_control=zenoh.CongestionControl.BLOCK)
        self._pong = threading.Lock()
        self._pong.acquire()
        self._sub_pong = s.declare_subscriber(k.pong, self._on_pong)
        self._pub_ping = s.declare_publisher(k.ping, express=True)
        self.node_info = self._wait_node(deadline)
        self.plant_channels = frozenset(self.node_info.get("channels", ()))
        for fname in ("mass_kg", "inertia_kgm2", "wheel_radius_m", "half_track_m"):
            theirs = self.node_info.get("robot", {}).get(fname)
            ours = getattr(self.robot, fname)
            if theirs is not None and theirs != ours:
                raise LinkInitializationError(
                    f"zenoh: plant node '{self.keys.robot_id}' has robot.{fname} = {theirs}, "
                    f"this controller expects {ours}")

    def _spawn(self, node_ep: str, plant_config: Any, rk4_step_s: float, deadline: float) -> None:
        if plant_config is not None and not isinstance(plant_config, (str, Path)):
            raise LinkInitializationError(
                f"zenoh: node='process' needs plant_config as a file path, got "
                f"{type(plant_config).__name__}; use node='thread' to pass an object")
        cmd = [sys.executable, "-m", "wmr_hil.bridges.zenoh", "node",
               "--robot-id", self.keys.robot_id, "--plant", self.plant_kind,
               "--listen", node_ep, "--no-connect",
               "--robot-json", json.dumps(asdict(self.robot)),
               "--initial-json", json.dumps(asdict(self.initial)),
               "--rk4-step", repr(rk4_step_s), "--ready-stdout", "--exit-on-stop",
               "--parent-pid", str(os.getpid())]
        if self._session_config_path is not None:
            cmd += ["--session-config", str(self._session_config_path)]
        if plant_config is not None:
            cmd += ["--plant-config", str(plant_config)]
        self._stderr = tempfile.TemporaryFile()
        self._proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._stderr,
                                      stdin=subprocess.DEVNULL)
        out = self._proc.stdout
        line = b""
        while not line.endswith(b"\n"):
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkInitializationError(
                    f"zenoh: plant node (pid {self._proc.pid}) not ready within "
                    f"{self.connect_timeout_s} s{self._node_stderr()}")
            r, _, _ = select.select([out], [], [], left)
            if r:
                ch = os.read(out.fileno(), 4096)
                if not ch:
                    rc = self._proc.wait(timeout=5)
                    raise LinkInitializationError(
                        f"zenoh: plant node exited with code {rc} before it was ready"
                        f"{self._node_stderr()}")
                line += ch
        if not line.startswith(b"READY"):
            raise LinkInitializationError(f"zenoh: plant node said {line[:200]!r}, expected READY")
        out.close()

    def _node_stderr(self) -> str:
        if self._stderr is None:
            return ""
        try:
            self._stderr.seek(0)
            tail = self._stderr.read()[-1500:].decode("utf-8", "replace").strip()
        except (OSError, ValueError):
            return ""
        return f"; its stderr ends with:\n{tail}" if tail else ""

    def _wait_node(self, deadline: float) -> dict[str, Any]:
        """Ping the node's info queryable until it answers and sees our publishers."""
        info = None
        while info is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkInitializationError(
                    f"zenoh: no plant node answered on '{self.keys.info}' via "
                    f"{self.connect_endpoints} within {self.connect_timeout_s} s")
            for reply in self.session.get(self.keys.info, timeout=min(left, 0.5)):
                if reply.ok is not None:
                    try:
                        info = json.loads(reply.ok.payload.to_string())
                    except ValueError:
                        self.malformed += 1
                        continue
                    break
        if info.get("version") != PROTOCOL_VERSION:
            raise LinkInitializationError(f"zenoh: plant node speaks protocol version "
                                          f"{info.get('version')!r}, expected {PROTOCOL_VERSION}")
        # the node declared its subscribers before its queryable; wait until we see them
        while not (self._pub_sync.matching_status.matching and self._pub_cmd.matching_status.matching
                   and self._pub_ping.matching_status.matching):
            if time.monotonic() > deadline:
                raise LinkInitializationError(
                    f"zenoh: plant node answered but does not subscribe to '{self.keys.sync}'")
            time.sleep(0.001)
        return info

    def _on_pong(self, sample: zenoh.Sample) -> None:
        try:
            self._pong.release()
        except RuntimeError:
            pass

    def ping(self, payload: bytes = bytes(35), timeout_s: float = 1.0) -> None:
        """One raw round trip to the node (diagnostics and the benchmark's baseline)."""
        self._pong.acquire(blocking=False)
        self._pub_ping.put(payload)
        if not self._pong.acquire(timeout=timeout_s):
            raise LinkTimeoutError(f"zenoh: no pong on '{self.keys.pong}' within {timeout_s} s")

    def node_stats(self, timeout_s: float = 2.0) -> dict[str, int]:
        """The node's counters (malformed, lost commands, ...), by an info query."""
        for reply in self.session.get(self.keys.info, timeout=timeout_s):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_string())["stats"]
        raise LinkTimeoutError(f"zenoh: no answer on '{self.keys.info}' within {timeout_s} s")

    # the seam --------------------------------------------------------------------
    def _on_state(self, sample: zenoh.Sample) -> None:
        """Lockstep: a STATE (or ERROR) answering the SYNC we wait for."""
        buf = sample.payload.to_bytes()
        try:
            typ, seq, body = decode(buf)
        except MalformedPayload:
            self.malformed += 1
            return
        if typ not in (T_STATE, T_ERROR):
            self.malformed += 1
            return
        if seq != self._expect:
            self.stale += 1
            return
        self._reply = body if typ == T_STATE else PlantError(f"plant node: {body}")
        self._expect = -1
        try:
            self._ready.release()
        except RuntimeError:
            pass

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
        if isinstance(r, Exception):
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
            self._pub_sync.put(encode_start(0, "lockstep", self.dt_s))
            self._meas = self._await_reply(0, "START", self.connect_timeout_s, None)
            return self._meas
        # wall: drop anything queued, start the node's clock, wait for its first STATE
        while self._sub_state.try_recv() is not None:
            pass
        self._pub_sync.put(encode_start(0, "wall", self.dt_s))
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
            if self._pending:
                payload = encode_sync(seq, dt_s, tau_left_nm, tau_right_nm, list(self._pending.items()))
                self._pending.clear()
            else:
                payload = _SYNC.pack(PROTOCOL_VERSION, T_SYNC, seq, dt_s, tau_left_nm, tau_right_nm, 0)
            self._pub_sync.put(payload)
            self.tx_count += 1
            r = self._await_reply(seq, "SYNC", self.exchange_timeout_s,
                                  self._meas.t_s if self._meas else None)
            self._meas = r
            return r
        if self._pending:
            self._pub_cmd.put(encode_cmd(seq, tau_left_nm, tau_right_nm, list(self._pending.items())))
            self._pending.clear()
        else:
            self._pub_cmd.put(_CMD.pack(PROTOCOL_VERSION, T_CMD, seq, tau_left_nm, tau_right_nm))
        self.tx_count += 1
        self._last_cmd_sent = seq
        self._drain()
        return self._meas

    def _drain(self) -> None:
        """Wall: take every queued STATE, count gaps, keep the freshest."""
        h = self._sub_state.try_recv
        latest = None
        last = self._last_rx_seq
        while True:
            smp = h()
            if smp is None:
                break
            buf = smp.payload.to_bytes()
            if len(buf) == 74 and buf[:2] == _STATE_HEAD:
                seq = int.from_bytes(buf[2:10], "little")
                m = None
            else:
                try:
                    typ, seq, m = decode(buf)
                except MalformedPayload:
                    self.malformed += 1
                    continue
                if typ == T_ERROR:
                    raise PlantError(f"plant node: {m}")
                if typ != T_STATE:
                    self.malformed += 1
                    continue
            if last is not None:
                if seq <= last:
                    self.stale += 1
                    continue
                if seq > last + 1:
                    self.lost += seq - last - 1
            last = seq
            latest = buf if m is None else m
            self.rx_count += 1
        if latest is not None:
            self._last_rx_seq = last
            self._meas = (Measurement(*_STATE.unpack(latest)[3:])
                          if isinstance(latest, bytes) else latest)
            self.rx_monotonic_ns = time.monotonic_ns()

    def set_plant_input(self, channel: str, value: float) -> None:
        if channel not in self.plant_channels:
            super().set_plant_input(channel, value)
        # rides in the next SYNC (lockstep) or CMD (wall): ordered with the step it is for,
        # one message per tick. wmr/<robot>/plant/faults is for other injectors.
        self._pending[channel] = float(value)

    def command_zero(self) -> None:
        if self.session is None or self.session.is_closed():
            return
        self._seq += 1
        self._pub_cmd.put(encode_cmd(self._seq, 0.0, 0.0))
        self._last_cmd_sent = self._seq
        self.zero_commands += 1

    def stats(self) -> dict[str, Any]:
        return {"mode": self.time_mode, "tx": self.tx_count, "rx": self.rx_count,
                "lost": self.lost, "malformed": self.malformed, "stale": self.stale,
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
                self._pub_sync.put(encode_stop(self._seq + 1))
            except Exception:
                pass
        if self._node is not None:
            self._node.stop()
            self._node = None
        if self._proc is not None:
            p = self._proc
            try:
                p.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                p.terminate()
                try:
                    p.wait(timeout=2.0)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(timeout=2.0)
            if p.stdout is not None and not p.stdout.closed:
                p.stdout.close()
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


# --------------------------------------------------------------------------- telemetry

class ZenohTelemetryPublisher:
    """Publish a run's live state on ``wmr/<robot>/telemetry`` every ``every_n_ticks`` calls.

    Its own session (any link can use it): it listens on ``tcp/127.0.0.1:<free port>``
    (``self.endpoint``) for watchers to connect, unless ``listen``/``connect`` say otherwise.
    Payload: UTF-8 JSON (encoding ``application/json``), see docs/zenoh.md. Never blocks
    the loop: congestion control is DROP.
    """

    def __init__(self, session_config: str | Path | None = None, robot_id: str = "wmr1",
                 every_n_ticks: int = 10, listen: list[str] | None = None,
                 connect: list[str] | None = None):
        if not (isinstance(every_n_ticks, int) and every_n_ticks >= 1):
            raise ConfigError(f"telemetry.every_n_ticks: must be an integer >= 1, got {every_n_ticks!r}")
        self.keys = Keys(robot_id)
        self.every_n_ticks = every_n_ticks
        if listen is None and session_config is None:
            listen = [loopback_endpoint(free_port())]
        if connect is None and session_config is None:
            connect = []
        cfg = session_config_fn(session_config, listen=listen, connect=connect)
        self.listen_endpoints = _endpoints(cfg, "listen")
        self.endpoint = self.listen_endpoints[0] if self.listen_endpoints else None
        self.session = open_session(cfg, "telemetry")
        self._pub = self.session.declare_publisher(
            self.keys.telemetry, encoding="application/json",
            congestion_control=zenoh.CongestionControl.DROP)
        self._calls = 0
        self.published = 0

    def publish(self, t: float, pose: Any, errors: dict | None = None,
                fault_estimates: dict | None = None, timing: dict | None = None) -> bool:
        """Count a call; publish on every ``every_n_ticks``-th. Returns True if it published."""
        k = self._calls
        self._calls = k + 1
        if k % self.every_n_ticks:
            return False
        return self.send(k, t, pose, errors, fault_estimates, timing)

    def send(self, tick: int, t: float, pose: Any, errors: dict | None = None,
             fault_estimates: dict | None = None, timing: dict | None = None,
             **extra: Any) -> bool:
        """Publish one message now (no decimation)."""
        if self.session is None:
            return False
        if not isinstance(pose, dict):
            pose = {"x_m": pose[0], "y_m": pose[1], "theta_rad": pose[2]}
        msg = {"v": PROTOCOL_VERSION, "seq": self.published, "robot": self.keys.robot_id,
               "tick": tick, "t_s": t, "pose": pose, "errors": errors or {},
               "fault_estimates": fault_estimates or {}, "timing": timing or {}, **extra}
        self._pub.put(json.dumps(_finite(msg), allow_nan=False, separators=(",", ":"),
                                 default=str))
        self.published += 1
        return True

    def close(self) -> None:
        if self.session is not None:
            try:
                self.session.close()
            finally:
                self.session = None

    def __enter__(self) -> "ZenohTelemetryPublisher":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


session_config_fn = session_config  # the name the telemetry class uses (its arg shadows it)

# --------------------------------------------------------------------------- CLI


def add_node_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot-id", default="wmr1", help="key chunk of this robot (default wmr1)")
    p.add_argument("--plant", choices=("fmu", "reference"), default="fmu",
                   help="plant to serve (default fmu)")
    p.add_argument("--plant-config", default=None, help="plant mapping/config file for the FMU")
    p.add_argument("--rk4-step", type=float, default=1e-3, help="max RK4 sub-step, s")
    p.add_argument("--session-config", default=None,
                   help="zenoh session config (default configs/zenoh/session.json5)")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="listen endpoint, e.g. tcp/127.0.0.1:7447 (repeatable; replaces the file's)")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="connect endpoint (repeatable; replaces the file's)")
    p.add_argument("--no-connect", action="store_true", help="connect to nothing (listen only)")
    p.add_argument("--robot-json", default=None, help="RobotParams as JSON (default Table 1)")
    p.add_argument("--initial-json", default=None, help="InitialState as JSON (default zeros)")
    p.add_argument("--ready-stdout", action="store_true",
                   help="print one READY line on stdout once serving")
    p.add_argument("--exit-on-stop", action="store_true", help="exit after the link's STOP")
    p.add_argument("--parent-pid", type=int, default=None,
                   help="exit when this parent process is gone")


def register_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``zenoh`` (the plant node) to the ``wmr-hil bridge`` subcommands."""
    p = subparsers.add_parser("zenoh", help="serve a plant as a zenoh motor-driver node",
                              description=ZenohPlantNode.__doc__)
    add_node_arguments(p)
    p.set_defaults(func=node_main)
    return p


def _json_arg(text: str | None, cls: type, what: str) -> Any:
    if text is None:
        return cls()
    try:
        return cls(**json.loads(text))
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{what}: expected a JSON object of {cls.__name__} fields, got "
                          f"{text!r} ({exc})") from exc


def node_main(args: argparse.Namespace) -> int:
    robot = _json_arg(args.robot_json, RobotParams, "--robot-json")
    initial = _json_arg(args.initial_json, InitialState, "--initial-json")
    connect = [] if args.no_connect else args.connect
    listen = args.listen
    if args.session_config is None and connect is None:
        connect = []  # a node listens; the default file's connect is for the link
    node = ZenohPlantNode(robot, initial, robot_id=args.robot_id, plant=args.plant,
                          plant_config=args.plant_config, rk4_step_s=args.rk4_step,
                          session_config_path=args.session_config, listen=listen,
                          connect=connect)
    node.open()
    if args.ready_stdout:
        sys.stdout.write("READY " + json.dumps({"pid": os.getpid(), "listen": node.listen}) + "\n")
        sys.stdout.flush()
    else:
        print(f"zenoh plant node '{args.robot_id}' ({args.plant}) listening on "
              f"{', '.join(node.listen)}; keys wmr/{args.robot_id}/...", file=sys.stderr)
    import signal
    signal.signal(signal.SIGTERM, lambda *_: node.stop())
    try:
        node.serve_forever(parent_pid=args.parent_pid, exit_on_stop=args.exit_on_stop)
    except KeyboardInterrupt:
        pass
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bridges.zenoh")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("node", help="serve a plant as a zenoh motor-driver node")
    add_node_arguments(p)
    p.set_defaults(func=node_main)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
