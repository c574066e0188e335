"""CAN settings: what a link config (``configs/can/can.toml``, ``cia402.toml``...) sets,
loaded and validated (every problem at once); the drive profile's own sections are handed
to the profile named by ``link.profile`` (through :mod:`.registry`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import ConfigError
from wmr_hil.config.inputs import check_input_file, read_toml
from wmr_hil.resources import config_path

from .frames import DEFAULT_DBC
from .registry import DRIVE_PROFILES, profile_class

CAN_CONFIG_DIR = config_path("can")
DEFAULT_CONFIG = CAN_CONFIG_DIR / "can.toml"

#: never: python-can's udp_multicast leaves the loopback (house rule)
FORBIDDEN_INTERFACES = ("udp_multicast",)

# linux/can/error.h error classes, carried in an error frame's id
_ERROR_CLASSES = ((0x001, "TX timeout"), (0x002, "lost arbitration"),
                  (0x004, "controller problem"), (0x008, "protocol violation"),
                  (0x010, "transceiver status"), (0x020, "no ACK on transmission"),
                  (0x040, "bus-off"), (0x080, "bus error"), (0x100, "controller restarted"))


# -- settings -------------------------------------------------------------------------------

@dataclass(frozen=True)
class CanSettings:
    """Everything ``configs/can/can.toml`` sets; units in the names."""

    interface: str = "virtual"
    channel: str = "vcan0"
    bitrate: int = 1_000_000
    dbc: str = str(DEFAULT_DBC)
    drive_node_id: int = 1
    localisation_node_id: int = 2
    mode: str = "lockstep"
    node: str = "thread"
    plant: str = "fmu"
    response_timeout_s: float = 1.0
    start_timeout_s: float = 20.0
    stale_after_s: float = 0.005
    state_check_every: int = 100
    load_warn: float = 0.70
    load_refuse: float = 1.00
    latency_samples: int = 65536
    #: node = "thread" on a virtual bus in lockstep: serve the node on the caller's thread
    inline_node: bool = True
    heartbeat_hz: float = 10.0
    counts_per_rev: int = 4096
    max_wall_step_s: float = 0.05
    profile: str = "wmr"
    #: the profile's own validated sections (see ``wmr_hil.bridges.can.profile``)
    profile_config: Any = None


#: can.toml section.key -> CanSettings field
_TOML_KEYS = {
    ("bus", "interface"): "interface", ("bus", "channel"): "channel",
    ("bus", "bitrate"): "bitrate", ("bus", "dbc"): "dbc",
    ("nodes", "drive"): "drive_node_id", ("nodes", "localisation"): "localisation_node_id",
    **{("link", k): k for k in ("profile", "mode", "node", "plant", "response_timeout_s", "start_timeout_s",
                                "stale_after_s", "state_check_every", "load_warn", "load_refuse",
                                "latency_samples", "inline_node")},
    **{("node", k): k for k in ("heartbeat_hz", "counts_per_rev", "max_wall_step_s")},
}
_FIELD_WHERE = {v: f"{s}.{k}" for (s, k), v in _TOML_KEYS.items()}
_CHOICES = {"mode": ("lockstep", "wall"), "node": ("thread", "process", "external"),
            "plant": ("fmu", "reference")}


def load_settings(path: str | Path | None = None, **overrides: Any) -> CanSettings:
    """Read ``can.toml`` (default: ``configs/can/can.toml``), apply the non-None overrides,
    validate; every problem is reported at once (:class:`ConfigError`)."""
    src = Path(path) if path is not None else DEFAULT_CONFIG
    problems: list[str] = []
    values: dict[str, Any] = {}
    raw = read_toml(src, "CAN settings")  # a file, readable, UTF-8 TOML: else ConfigError
    link_table = raw.get("link") if isinstance(raw.get("link"), dict) else {}  # else reported below
    prof = overrides.get("profile") or link_table.get("profile", "wmr")
    pcls = profile_class(prof) if isinstance(prof, str) and prof in DRIVE_PROFILES else None
    psections: dict[str, Any] = {}
    for section, table in raw.items():
        if pcls is not None and section in pcls.SECTIONS:
            psections[section] = table
            continue
        if not isinstance(table, dict):
            problems.append(f"{section}: expected a table, got {table!r}")
            continue
        for key, val in table.items():
            name = _TOML_KEYS.get((section, key))
            if name is None:
                known = ", ".join(f"{s}.{k}" for s, k in _TOML_KEYS)
                problems.append(f"{section}.{key}: unknown key; known keys are: {known}")
            else:
                values[name] = val
    if isinstance(values.get("dbc"), str) and values["dbc"] and not Path(values["dbc"]).is_absolute():
        values["dbc"] = str((src.parent / values["dbc"]).resolve())
    for k, v in overrides.items():
        if v is not None:
            values[k] = v
    types = {f.name: f.type for f in fields(CanSettings)}
    clean: dict[str, Any] = {}
    for name, val in values.items():
        where = _FIELD_WHERE.get(name, name)
        t = types[name]
        if t == "str":
            if isinstance(val, Path):
                val = str(val)
            if not isinstance(val, str) or not val:
                problems.append(f"{where}: expected a non-empty string, got {val!r}")
                continue
        elif t == "bool":
            if not isinstance(val, bool):
                problems.append(f"{where}: expected true or false, got {val!r}")
                continue
        elif t == "int":
            if isinstance(val, bool) or not isinstance(val, int):
                problems.append(f"{where}: expected an integer, got {val!r}")
                continue
        elif t == "float":
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
                problems.append(f"{where}: expected a finite number, got {val!r}")
                continue
            val = float(val)
        clean[name] = val
    s = replace(CanSettings(), **clean)
    # bounds, once the types are right
    def need(field: str, ok: bool, what: str) -> None:
        if field in clean or field not in values:
            if not ok:
                problems.append(f"{_FIELD_WHERE.get(field, field)}: {what}, got {getattr(s, field)!r}")
    need("interface", s.interface not in FORBIDDEN_INTERFACES,
         "python-can's udp_multicast is not allowed (loopback only); use virtual or socketcan")
    for f, choices in _CHOICES.items():
        need(f, getattr(s, f) in choices, f"must be one of {', '.join(choices)}")
    need("bitrate", 10_000 <= s.bitrate <= 1_000_000, "must be 10000..1000000 bit/s (classic CAN)")
    for f in ("drive_node_id", "localisation_node_id"):
        need(f, 1 <= getattr(s, f) <= 127, "must be a node id 1..127")
    if s.drive_node_id == s.localisation_node_id:
        problems.append(f"nodes.localisation: must differ from nodes.drive, both are {s.drive_node_id}")
    for f in ("response_timeout_s", "start_timeout_s", "stale_after_s", "heartbeat_hz",
              "max_wall_step_s", "load_warn", "load_refuse"):
        need(f, getattr(s, f) > 0, "must be > 0")
    for f in ("state_check_every", "latency_samples", "counts_per_rev"):
        need(f, getattr(s, f) >= 1, "must be >= 1")
    need("counts_per_rev", s.counts_per_rev <= 32768, "must be <= 32768 (a 16-bit encoder count)")
    need("load_warn", s.load_warn <= s.load_refuse, f"must be <= link.load_refuse ({s.load_refuse})")
    try:
        check_input_file(s.dbc, "bus.dbc")  # a readable file, then a DBC (read strictly)
    except ConfigError as exc:
        problems.append(str(exc))
    else:
        from .logdecode import dbc_problem
        why = dbc_problem(s.dbc)
        if why is not None:
            problems.append(f"bus.dbc: {s.dbc} {why}")
    if pcls is None:
        problems.append(f"link.profile: must be one of {', '.join(DRIVE_PROFILES.names())}, got {prof!r}")
    else:
        pconf, pprob = pcls.load_config(psections, src.parent)
        problems.extend(pprob)
        s = replace(s, profile_config=pconf)
    if problems:
        raise ConfigError(problems, source=str(src))
    return s
