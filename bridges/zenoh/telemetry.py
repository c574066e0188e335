"""zenoh bridge: the telemetry publisher (a run's live state as JSON, any link)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import zenoh

from wmr_hil.exceptions import ConfigError
from wmr_hil.run.mcap_record import jsonable

from .session import _endpoints, close_session, free_port, loopback_endpoint, open_session
from .session import session_config as _session_config  # the class's argument shadows the name
from .wire import PROTOCOL_VERSION, Keys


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
        self.key = self.keys.telemetry
        self.every_n_ticks = every_n_ticks
        if listen is None and session_config is None:
            listen = [loopback_endpoint(free_port())]
        if connect is None and session_config is None:
            connect = []
        cfg = _session_config(session_config, listen=listen, connect=connect)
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
        self._pub.put(json.dumps(jsonable(msg), allow_nan=False, separators=(",", ":"),
                                 default=str))
        self.published += 1
        return True

    def close(self) -> None:
        close_session(self)

    def __enter__(self) -> "ZenohTelemetryPublisher":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
