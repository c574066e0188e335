"""``wmr-hil validate`` on a zenoh session config (``.json5``) or the key table
(``keys.toml``): parsed and checked as the link would, without opening a session."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import ConfigError

from .session import _endpoints, _is_loopback, session_config
from .wire import CHANNEL_IDS, KEY_TEMPLATES, PROTOCOL_VERSION, TYPE_NAMES


def check_link_config(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    if p.suffix.lower() == ".toml":
        return _check_keys(p)
    cfg = session_config(p, require_loopback=False)
    eps = {s: _endpoints(cfg, s) for s in ("listen", "connect")}
    warnings = [f"{s}.endpoints: {e} is not loopback (only for an explicit deployment; the "
                f"project's own sessions use tcp/127.0.0.1)" for s, es in eps.items() for e in es
                if not _is_loopback(e)]
    lines = [f"listen {eps['listen'] or 'none'}, connect {eps['connect'] or 'none'}; "
             "multicast and gossip scouting are forced off when it is used"]
    return {"kind": "zenoh session config", "lines": lines, "warnings": warnings}


def _check_keys(p: Path) -> dict[str, Any]:
    doc = tomllib.loads(p.read_text(encoding="utf-8"))
    problems = []
    keys, wire = doc.get("keys", {}), doc.get("wire", {})
    for k, v in KEY_TEMPLATES.items():
        if keys.get(k) != v:
            problems.append(f"keys.{k}: the wire protocol uses {v!r}, got {keys.get(k)!r}")
    for k in set(keys) - set(KEY_TEMPLATES):
        problems.append(f"keys.{k}: unknown key; known: {', '.join(KEY_TEMPLATES)}")
    if wire.get("version") != PROTOCOL_VERSION:
        problems.append(f"wire.version: the protocol is version {PROTOCOL_VERSION}, got {wire.get('version')!r}")
    if wire.get("types") != {v: k for k, v in TYPE_NAMES.items()}:
        problems.append(f"wire.types: must be {dict((v, k) for k, v in TYPE_NAMES.items())}")
    if wire.get("channels") != CHANNEL_IDS:
        problems.append(f"wire.channels: must be {CHANNEL_IDS}, got {wire.get('channels')!r}")
    if problems:
        raise ConfigError(problems, source=str(p))
    return {"kind": "zenoh key table", "lines": [f"{len(keys)} key expressions, wire version "
                                                  f"{PROTOCOL_VERSION}: as bridges/zenoh/wire.py"],
            "warnings": []}
