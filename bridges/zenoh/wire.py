"""zenoh bridge: key expressions and the binary wire format (pure: no session, no I/O).

Documented in ``docs/zenoh.md`` and mirrored in ``configs/zenoh/keys.toml``. Every
``encode_*`` is a small pure function returning ``bytes``; :func:`decode` turns any payload
back into ``(type, seq, body)`` or raises :class:`MalformedPayload`.
"""

from __future__ import annotations

import struct
from typing import Any, Iterable

from wmr_hil.exceptions import ConfigError, UnsupportedChannelError
from wmr_hil.control.signals import Measurement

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

#: 2: every message carries the session id of the link that opened the session
PROTOCOL_VERSION = 2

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

# all little-endian, no padding; header = version u8, type u8, seq u64, session u64
# (session: chosen at random by the link that opens the session, echoed by the node;
# each end obeys only its own session's messages, see docs/zenoh.md "What the bus guarantees")
_HDR = struct.Struct("<BBQQ")
_START = struct.Struct("<BBQQBd")           # mode u8, dt_s f64
_SYNC = struct.Struct("<BBQQdddB")          # dt_s, tau_left_nm, tau_right_nm, n_inputs u8
_CMD = struct.Struct("<BBQQdd")             # tau_left_nm, tau_right_nm [, n_inputs u8, items]
_STATE = struct.Struct("<BBQQ8d")           # the 8 Measurement fields, in their order
_FAULTS = struct.Struct("<BBQQB")           # n_inputs u8
_ITEM = struct.Struct("<Bd")                # channel id u8, value f64
_STATE_BODY = struct.Struct("<8d")         # a STATE after its header
#: where the session id sits in every header
SESSION_SLICE = slice(10, 18)


def new_session() -> int:
    """A random, non-zero 64-bit session id (0 means "no session")."""
    import os
    return int.from_bytes(os.urandom(8), "little") or 1


def session_bytes(session: int) -> bytes:
    return session.to_bytes(8, "little")


def session_of(buf: bytes) -> int:
    """The session id of a payload that :func:`decode` accepted."""
    return int.from_bytes(buf[10:18], "little")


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


#: SYNC with k plant inputs, and k items alone, as one struct each (built on first use):
#: one pack/unpack call per message on the hot path instead of one per item.
_SYNC_K: dict[int, struct.Struct] = {0: _SYNC}
_ITEMS_K: dict[int, struct.Struct] = {}


def _sync_struct(k: int) -> struct.Struct:
    st = _SYNC_K.get(k)
    if st is None:
        st = _SYNC_K[k] = struct.Struct(_SYNC.format + "Bd" * k)
    return st


def _items_struct(k: int) -> struct.Struct:
    st = _ITEMS_K.get(k)
    if st is None:
        st = _ITEMS_K[k] = struct.Struct("<" + "Bd" * k)
    return st


def encode_start(seq: int, mode: str, dt_s: float, session: int = 0) -> bytes:
    return _START.pack(PROTOCOL_VERSION, T_START, seq, session, MODE_IDS[mode], dt_s)


def encode_sync(seq: int, dt_s: float, tau_l: float, tau_r: float,
                faults: list[tuple[str, float]] | tuple = (), session: int = 0) -> bytes:
    if not faults:
        return _SYNC.pack(PROTOCOL_VERSION, T_SYNC, seq, session, dt_s, tau_l, tau_r, 0)
    flat = []
    for ch, val in faults:
        cid = CHANNEL_IDS.get(ch)
        if cid is None:
            raise UnsupportedChannelError(f"zenoh: plant channel '{ch}' has no wire id; "
                                          f"known: {', '.join(CHANNEL_IDS)}")
        flat += (cid, val)
    try:
        return _sync_struct(len(faults)).pack(PROTOCOL_VERSION, T_SYNC, seq, session, dt_s, tau_l,
                                              tau_r, len(faults), *flat)
    except struct.error as exc:
        raise UnsupportedChannelError(f"zenoh: plant inputs {list(faults)!r} are not numbers: "
                                      f"{exc}") from exc


def encode_cmd(seq: int, tau_l: float, tau_r: float,
               faults: list[tuple[str, float]] | tuple = (), session: int = 0) -> bytes:
    head = _CMD.pack(PROTOCOL_VERSION, T_CMD, seq, session, tau_l, tau_r)
    if not faults:
        return head
    return head + bytes((len(faults),)) + _items(faults)


def encode_state(seq: int, m: Measurement | tuple, session: int = 0) -> bytes:
    return _STATE.pack(PROTOCOL_VERSION, T_STATE, seq, session, *m)


def encode_faults(seq: int, faults: list[tuple[str, float]], session: int = 0) -> bytes:
    return _FAULTS.pack(PROTOCOL_VERSION, T_FAULTS, seq, session, len(faults)) + _items(faults)


def encode_stop(seq: int, session: int = 0) -> bytes:
    return _HDR.pack(PROTOCOL_VERSION, T_STOP, seq, session)


def encode_error(seq: int, message: str, session: int = 0) -> bytes:
    return (_HDR.pack(PROTOCOL_VERSION, T_ERROR, seq, session)
            + message.encode("utf-8", "replace")[:4000])


def _decode_items(buf: bytes, off: int, n: int) -> list[tuple[str, float]]:
    if len(buf) != off + n * _ITEM.size:
        raise MalformedPayload(f"{n} plant inputs need {off + n * _ITEM.size} bytes, got {len(buf)}")
    if not n:
        return []
    flat = _items_struct(n).unpack_from(buf, off)
    names = CHANNEL_NAMES
    out = []
    for i in range(0, 2 * n, 2):
        name = names.get(flat[i])
        if name is None:
            raise MalformedPayload(f"unknown plant channel id {flat[i]}")
        out.append((name, flat[i + 1]))
    return out


def state_seq(buf: bytes, session: bytes | None = None) -> int:
    """The sequence number of a well-formed STATE (of ``session``, its 8 bytes, when
    given), or -1 for any other payload (the links' hot path; anything else goes
    through :func:`decode`)."""
    if len(buf) == _STATE.size and buf[0] == PROTOCOL_VERSION and buf[1] == T_STATE and (
            session is None or buf[10:18] == session):
        return int.from_bytes(buf[2:10], "little")
    return -1


def state_measurement(buf: bytes) -> Measurement:
    """The Measurement of a STATE that :func:`state_seq` accepted."""
    return Measurement._make(_STATE_BODY.unpack_from(buf, _HDR.size))


def decode(buf: bytes) -> tuple[int, int, Any]:
    """Decode any message -> ``(type, seq, body)``; raises :class:`MalformedPayload`."""
    if len(buf) < _HDR.size:
        raise MalformedPayload(f"payload of {len(buf)} bytes is shorter than the {_HDR.size}-byte header")
    ver, typ, seq, _session = _HDR.unpack_from(buf)
    if ver != PROTOCOL_VERSION:
        raise MalformedPayload(f"protocol version {ver}, expected {PROTOCOL_VERSION}")
    n = len(buf)
    if typ == T_STATE:
        if n != _STATE.size:
            raise MalformedPayload(f"STATE must be {_STATE.size} bytes, got {n}")
        return typ, seq, Measurement(*_STATE.unpack(buf)[4:])
    if typ == T_SYNC:
        if n < _SYNC.size:
            raise MalformedPayload(f"SYNC must be >= {_SYNC.size} bytes, got {n}")
        _, _, _, _, dt, tl, tr, k = _SYNC.unpack_from(buf)
        return typ, seq, (dt, tl, tr, _decode_items(buf, _SYNC.size, k))
    if typ == T_CMD:
        if n == _CMD.size:
            return typ, seq, (*_CMD.unpack(buf)[4:], [])
        if n < _CMD.size + 1:
            raise MalformedPayload(f"CMD must be {_CMD.size} bytes, or more with plant inputs, got {n}")
        return typ, seq, (*_CMD.unpack_from(buf)[4:], _decode_items(buf, _CMD.size + 1, buf[_CMD.size]))
    if typ == T_FAULTS:
        if n < _FAULTS.size:
            raise MalformedPayload(f"FAULTS must be >= {_FAULTS.size} bytes, got {n}")
        return typ, seq, _decode_items(buf, _FAULTS.size, _FAULTS.unpack_from(buf)[4])
    if typ == T_START:
        if n != _START.size:
            raise MalformedPayload(f"START must be {_START.size} bytes, got {n}")
        _, _, _, _, mode, dt = _START.unpack(buf)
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
