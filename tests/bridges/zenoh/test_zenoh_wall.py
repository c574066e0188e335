"""Wall clock over zenoh: 10 s at 1 kHz, controller and node in two processes, no sample lost.

Loss is asserted by sequence counters (every STATE the node sent reached the link, every
CMD the link sent reached the node), never by timing.
"""

from __future__ import annotations

import pytest

zenoh = pytest.importorskip("zenoh")

from wmr_hil.bridges import zenoh as zb  # noqa: E402
from wmr_hil.run.clock import WallClock  # noqa: E402
from wmr_hil.run.loop import run_realtime  # noqa: E402
from wmr_hil.control.metrics import MetricsAccumulator  # noqa: E402

from test_zenoh_link import controller, schedule  # noqa: E402

pytestmark = [pytest.mark.zenoh, pytest.mark.slow]


def test_wall_clock_10s_at_1khz_loses_no_sample():
    link = zb.ZenohLink(dt_s=1e-3, mode="wall", node="process", plant="reference")
    res = run_realtime(link, controller(), schedule(), 1e-3, 10.0,
                       MetricsAccumulator(1.0, 10.0, 3.0), clock=WallClock(),
                       handle_signals=False, watchdog_timeout_s=0.5)
    assert res.completed, res.stop_reason
    s = link.stats()
    node = link.final_node_stats
    assert node is not None, "node counters not read at shutdown"
    # controller -> node: every CMD seq arrived (tx counts loop ticks; +1 zero command)
    assert node["cmd_lost"] == 0 and node["malformed"] == 0
    assert node["cmd"] == s["tx"] + link.zero_commands
    # node -> controller: no gap in STATE sequence numbers over >= 10 s of node clock
    assert s["lost"] == 0 and s["malformed"] == 0 and s["stale"] == 0
    assert s["last_rx_seq"] > 0 and s["rx"] == s["last_rx_seq"] + 1
    print(f"\nwall over zenoh: link {s}, node {node}, timing {res.timing}")
    assert res.ticks + res.timing["missed_deadlines"] == 10000
