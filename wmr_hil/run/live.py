"""The live view (``wmr-hil run ... --live [--live-port N] [--live-wait S]``): the running
loop's rows on a Foxglove WebSocket server (``foxglove-sdk``, protocol
``foxglove.websocket.v1``) bound to 127.0.0.1 only, with the channels of the Foxglove
recording (:mod:`wmr_hil.run.foxglove`): open Foxglove, "Open connection",
``ws://127.0.0.1:PORT``, and the layout ``configs/foxglove/wmr_hil_layout.json``.

Every n-th row (:data:`LIVE_RATE_HZ`) reaches the server as the Recorder's rows do (a sink beside the CSV, or alone when
nothing is recorded); the SDK encodes each message and queues it for each subscribed
client in its own threads, so the tick never waits on a socket: a slow client loses its
oldest messages (the SDK's backlog), the loop does not slow down
(``benchmarks/bench_live.py`` measures the tick with and without it).

``--live-wait S``: before the run starts, wait up to S seconds for a viewer: from its first
subscription, a further :data:`SETTLE_S` for the rest of its subscriptions, so a viewer
sees the run from its first row (a lockstep run may be over in seconds).
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

from wmr_hil.run.foxglove import FoxgloveStream, need_foxglove
from wmr_hil.run.recording import COLUMNS

#: after a viewer's first subscription, how long to wait for its others [s]
SETTLE_S = 0.3
#: the loopback address the server binds (never another)
HOST = "127.0.0.1"
#: rows a second sent to viewers (every n-th row of the run, n = round(1 / (rate dt)),
#: at least 1): a viewer draws at screen rate, and 16 channels at 1 kHz would overrun the
#: SDK's per-client backlog (1024 messages) within a tick of a lockstep run
LIVE_RATE_HZ = 50.0


class _Listener:
    """foxglove-sdk's ServerListener: counts subscriptions (all other callbacks absent)."""

    def __init__(self, view: "LiveView"):
        self.view = view

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.view._cond:
            self.view.subscriptions.add((client.id, channel.topic))
            if self.view.first_subscribed is None:
                self.view.first_subscribed = time.monotonic()
            self.view._cond.notify_all()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self.view._cond:
            self.view.subscriptions.discard((client.id, channel.topic))


class LiveView:
    """A Foxglove WebSocket server on 127.0.0.1:``port`` (0: a free port) carrying one run's
    channels; made before the run (the channels are advertised at once), closed after it."""

    def __init__(self, port: int, meta: dict[str, Any], dt_s: float = 1e-3):
        fg = need_foxglove("--live")
        self.every = max(1, round(1.0 / (LIVE_RATE_HZ * dt_s)))
        self.ctx = fg.Context()
        self.subscriptions: set[tuple[int, str]] = set()
        self.first_subscribed: float | None = None
        self._cond = threading.Condition()
        self.stream = FoxgloveStream(COLUMNS, meta, context=self.ctx)
        try:
            self.server = fg.start_server(name="wmr-hil", host=HOST, port=port, context=self.ctx,
                                          server_listener=_Listener(self))
        except Exception as exc:  # the port is taken, or not ours to bind
            from wmr_hil.exceptions import ConfigError
            raise ConfigError(f"--live-port: cannot serve on {HOST}:{port}: {exc}") from None
        self.port = self.server.port
        self.url = f"ws://{HOST}:{self.port}"
        self.closed = False

    def wait_for_viewer(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a subscription, then :data:`SETTLE_S` for the rest;
        True when a viewer subscribed."""
        end = time.monotonic() + timeout_s
        with self._cond:
            while self.first_subscribed is None:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        time.sleep(SETTLE_S)
        return True

    def sink(self) -> "LiveSink":
        return LiveSink(self)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.server.stop()


class LiveSink:
    """The rows to the live view; also stands in for the Recorder when nothing is recorded
    (``write``, ``flush``, ``mark_final``, ``close``, ``failure``)."""

    def __init__(self, view: LiveView):
        self.view = view
        self.rows = 0
        self.sent = 0
        self._every = view.every
        self.failure: str | None = None
        self.final: str | None = None
        self.closed = False

    def write(self, row: Any) -> None:
        if self.rows % self._every == 0:
            self.sent += 1
            self.view.stream.write(row)
        self.rows += 1

    def flush(self) -> None:
        """Nothing to do: the SDK sends as it goes."""

    def mark_final(self, reason: str) -> None:
        self.final = reason  # the safe stop's row was just written (sent if on the grid)

    def close(self, result: dict[str, Any] | None = None) -> None:
        if not self.closed:
            self.closed = True
            self.view.stream.finish(result)


def attach(live: LiveView | None, recorder: Any) -> Any:
    """The recorder the loop gets: ``recorder`` with the live sink beside its files, or the
    live sink alone."""
    if live is None:
        return recorder
    if recorder is None:
        return live.sink()
    recorder.add_sink(live.sink())
    return recorder


def announce(live: LiveView) -> None:
    print(f"live: Foxglove WebSocket server on {live.url} (Foxglove: Open connection, "
          f"{live.url}; layout configs/foxglove/wmr_hil_layout.json)", file=sys.stderr, flush=True)
