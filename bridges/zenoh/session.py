"""zenoh bridge: session configuration, loopback-only by default.

Every session is opened from ``configs/zenoh/session.json5`` (or an explicit deployment
file); multicast and gossip scouting are forced off whatever the file says, and the
default file's endpoints must be ``tcp/127.0.0.1``.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any

import zenoh

from wmr_hil.exceptions import LinkConfigError, LinkInitializationError
from wmr_hil.resources import config_path

DEFAULT_SESSION_CONFIG = config_path("zenoh", "session.json5")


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
        raise LinkConfigError(f"zenoh.session_config: no such file '{p}'")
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
    except zenoh.ZError as exc:  # the file, or an endpoint given to it, is bad input
        raise LinkConfigError(f"zenoh.session_config '{p}': {exc}") from exc
    unicast = json.loads(cfg.get_json("transport/unicast"))
    if unicast.get("lowlatency") and (unicast.get("qos") or {}).get("enabled"):
        raise LinkConfigError(
            f"zenoh.session_config '{p}': transport.unicast.lowlatency = true needs "
            f"transport.unicast.qos.enabled = false (zenoh's low-latency transport has no "
            f"QoS), got qos.enabled = true")
    if require_loopback:
        eps = list(_endpoints(cfg, "listen")) + list(_endpoints(cfg, "connect"))
        bad = [e for e in eps if not _is_loopback(e)]
        if bad:
            raise LinkConfigError(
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


def close_session(owner: Any) -> None:
    """Close ``owner.session`` (if it is open) and forget it, even when closing raises."""
    if owner.session is not None:
        try:
            owner.session.close()
        finally:
            owner.session = None
