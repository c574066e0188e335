"""``wmr-hil validate`` on a CAN link config (``can.toml``) or a DBC file: loaded and
checked as the link would, without opening a bus."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .settings import load_settings


def check_link_config(path: str | Path) -> dict[str, Any]:
    """Check a CAN link config, or a DBC for the ``wmr`` protocol; raises on a problem."""
    p = Path(path)
    if p.suffix.lower() == ".dbc":
        from .protocol import Protocol

        proto = Protocol(p)
        return {"kind": "CAN database (wmr protocol)", "warnings": [], "lines": [
            f"{len(proto.db.messages)} messages; the protocol's {len(proto.msg)} are present"]}
    s = load_settings(p)
    lines = [f"profile {s.profile}, interface {s.interface} channel '{s.channel}' at "
             f"{s.bitrate} bit/s, mode {s.mode}, node {s.node}, plant {s.plant}, "
             f"drive node {s.drive_node_id}, localisation node {s.localisation_node_id}"]
    if s.profile == "wmr":
        from .protocol import Protocol

        proto = Protocol(s.dbc, s.drive_node_id, s.localisation_node_id)
        lines.append(f"  bus.dbc {s.dbc}: the protocol's {len(proto.msg)} messages present, "
                     f"frame ids " + ", ".join(f"{n} 0x{f:X}" for n, f in proto.frame_id.items()))
    return {"kind": "CAN link config", "lines": lines, "warnings": []}
