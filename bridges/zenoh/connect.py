"""zenoh bridge: how :class:`~.link.ZenohLink` reaches its plant node at set-up: the node
started (a thread or a process) or found (external), the session opened, the node's info
queried until it answers and sees our publishers, the robot it serves compared with ours;
and the link's diagnostics round trips (``ping``, ``node_stats``)."""

from __future__ import annotations

import json
import threading
import time
from typing import Any

import zenoh

from wmr_hil.exceptions import LinkInitializationError, LinkTimeoutError

from .node import ZenohPlantNode
from .process import node_command, start_node, wait_ready
from .session import _endpoints, free_port, loopback_endpoint, open_session, session_config
from .wire import PROTOCOL_VERSION


class NodeConnection:
    """The set-up half of :class:`~.link.ZenohLink` (a mixin: it uses the link's
    ``keys``, ``robot``, ``initial``, ``node_kind``, ``plant_kind``, ``time_mode``,
    ``connect_timeout_s``, ``_session_config_path`` and ``_on_state``)."""

    # set-up ----------------------------------------------------------------------
    def _connect(self, plant_config: Any, endpoint: str | None, rk4_step_s: float) -> None:
        deadline = time.monotonic() + self.connect_timeout_s
        path = self._session_config_path
        session_config(path, listen=[], connect=[])  # a bad file is bad input: before any node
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
        cmd = node_command(node_ep, self.keys.robot_id, self.plant_kind, self.robot, self.initial,
                           rk4_step_s, plant_config, self._session_config_path)
        self._proc, self._stderr = start_node(cmd)
        wait_ready(self._proc, self._stderr, deadline, self.connect_timeout_s)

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
