"""The ``wmr`` protocol: ``configs/can/wmr.dbc`` with frame ids remapped to the configured node
ids. Frames are encoded and decoded as cantools does it: per tick through the struct codecs
of :mod:`.codec` (checked against cantools when built), elsewhere through cantools itself."""

from __future__ import annotations

import collections
from pathlib import Path
from typing import Any, Mapping

import can
import cantools

from wmr_hil.exceptions import LinkConfigError

from ..busload import profile_load
from ..codec import codec_for
from ..frames import CYCLE_RX, CYCLE_TX, DEFAULT_DBC, NODE_OF, PLANT_FAULT_FRAMES

# -- the protocol -----------------------------------------------------------------------------

class Protocol:
    """The DBC, with frame ids remapped to the configured node ids; Message objects fetched once.

    A node-scoped frame id is ``(dbc_id & 0x780) | node_id`` (CANopen: 4-bit function
    code, 7-bit node id); SYNC keeps its id.
    """

    def __init__(self, dbc: str | Path = DEFAULT_DBC, drive_node_id: int = 1,
                 localisation_node_id: int = 2):
        try:
            self.db = cantools.database.load_file(str(dbc))
        except Exception as exc:
            raise LinkConfigError(f"bus.dbc: cannot load {dbc}: {exc}") from exc
        self.node_ids = {"drive": drive_node_id, "localisation": localisation_node_id}
        needed = ("SYNC", *CYCLE_TX[:1], *CYCLE_RX, *PLANT_FAULT_FRAMES, "NodeCommand", "HeartbeatDrive")
        missing = [n for n in needed if n not in {m.name for m in self.db.messages}]
        if missing:
            raise LinkConfigError(f"bus.dbc: {dbc} lacks message(s) {', '.join(missing)}")
        self.msg: dict[str, cantools.database.Message] = {n: self.db.get_message_by_name(n) for n in needed}
        self.frame_id: dict[str, int] = {}
        for n, m in self.msg.items():
            node = NODE_OF.get(n)
            fid = m.frame_id if node is None else (m.frame_id & 0x780) | self.node_ids[node]
            self.frame_id[n] = fid
        dup = collections.Counter(self.frame_id.values())
        clash = sorted(n for n, f in self.frame_id.items() if dup[f] > 1)
        if clash:
            raise LinkConfigError(
                f"nodes: the node ids {self.node_ids} give frames {', '.join(clash)} the same id")
        self.name_of = {f: n for n, f in self.frame_id.items()}
        #: per message: (name, minimum, maximum) of every signal with bounds
        self.bounds = {n: tuple((s.name, s.minimum, s.maximum) for s in m.signals
                                if s.minimum is not None and s.maximum is not None)
                       for n, m in self.msg.items()}
        #: per message: the codec (values as tuples in signal order) and the bounds checks
        #: as (index in that tuple, minimum, maximum)
        self.codec = {n: codec_for(m) for n, m in self.msg.items()}
        self.checks = {n: tuple((i, s.minimum, s.maximum) for i, s in enumerate(m.signals)
                                if s.minimum is not None and s.maximum is not None)
                       for n, m in self.msg.items()}

    def length(self, name: str) -> int:
        return self.msg[name].length

    def frame(self, name: str, data: Mapping[str, float]) -> can.Message:
        """An outgoing frame, encoded by cantools (strict: values within the DBC's bounds)."""
        return can.Message(arbitration_id=self.frame_id[name], is_extended_id=False,
                           data=self.msg[name].encode(dict(data)), is_rx=False)

    def decode(self, frame_id: int, data: bytes) -> tuple[str, dict[str, Any]]:
        """Decode a frame by its (remapped) id; raises ``KeyError`` for an unknown id."""
        name = self.name_of[frame_id]
        return name, self.msg[name].decode(bytes(data), decode_choices=False)


def wmr_schedule(protocol: Protocol, heartbeat_hz: float = 10.0) -> dict[str, Any]:
    """The ``wmr`` profile's frames: TorqueCmd, SYNC and four feedback frames per tick, the
    drive heartbeat at ``heartbeat_hz``, the plant-fault frames on change."""
    return {"per_tick": [(n, protocol.length(n)) for n in (*CYCLE_TX, *CYCLE_RX)],
            "periodic": [("HeartbeatDrive", protocol.length("HeartbeatDrive"), heartbeat_hz)],
            "on_change": [(n, protocol.length(n)) for n in PLANT_FAULT_FRAMES]}


def schedule_load(protocol: Protocol, rate_hz: float, bitrate_bps: int,
                  heartbeat_hz: float = 10.0, warn: float = 0.70, refuse: float = 1.00) -> dict[str, Any]:
    """The load the ``wmr`` schedule puts on the bus, worst-case stuffing (see
    :func:`profile_load`)."""
    return profile_load(wmr_schedule(protocol, heartbeat_hz), rate_hz, bitrate_bps, warn, refuse)
