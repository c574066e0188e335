"""HIL over eclipse-zenoh (1.x): both ends of one protocol, and a telemetry publisher.

One module per role:

- :mod:`.wire`: key expressions (:class:`Keys`) and the binary payloads (``encode_*``,
  :func:`decode`), pure functions; documented in ``docs/zenoh.md``;
- :mod:`.session`: session configs, loopback-only by default (multicast and gossip
  scouting forced off), :func:`open_session`;
- :mod:`.node`: :class:`ZenohPlantNode`, the simulated motor-driver node (plant end);
- :mod:`.process`: the node as its own process;
- :mod:`.link`: :class:`ZenohLink` (registry name ``zenoh``), the controller end;
- :mod:`.telemetry`: :class:`ZenohTelemetryPublisher`, a run's live state as JSON;
- :mod:`.cli`: ``python -m wmr_hil.bridges.zenoh node ...`` / ``wmr-hil bridge zenoh``.
"""

from .cli import add_node_arguments, main, node_main, register_cli
from .link import ZenohLink
from .node import ZenohPlantNode, make_plant
from .session import (DEFAULT_SESSION_CONFIG, _endpoints, free_port, loopback_endpoint,
                      open_session, session_config)
from .telemetry import ZenohTelemetryPublisher
from .wire import (_CMD, _FAULTS, _HDR, _ITEM, _START, _STATE, _SYNC, CHANNEL_IDS,
                   CHANNEL_NAMES, KEY_TEMPLATES, MODE_IDS, MODE_NAMES, PROTOCOL_VERSION, T_CMD,
                   T_ERROR, T_FAULTS, T_START, T_STATE, T_STOP, T_SYNC, TYPE_NAMES, Keys,
                   MalformedPayload, decode, encode_cmd, encode_error, encode_faults,
                   encode_start, encode_state, encode_stop, encode_sync)

__all__ = [
    "ZenohLink", "ZenohPlantNode", "ZenohTelemetryPublisher", "Keys", "MalformedPayload",
    "decode", "encode_cmd", "encode_error", "encode_faults", "encode_start", "encode_state",
    "encode_stop", "encode_sync", "session_config", "open_session", "free_port",
    "loopback_endpoint", "make_plant", "register_cli", "main", "node_main",
    "add_node_arguments", "DEFAULT_SESSION_CONFIG", "KEY_TEMPLATES", "CHANNEL_IDS",
    "CHANNEL_NAMES", "MODE_IDS", "MODE_NAMES", "PROTOCOL_VERSION", "TYPE_NAMES",
    "T_CMD", "T_ERROR", "T_FAULTS", "T_START", "T_STATE", "T_STOP", "T_SYNC",
]
