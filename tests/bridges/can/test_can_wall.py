"""A wall-clock run over CAN (virtual): >= 10 s at 1 kHz, no frame lost (by counters).

Timing is reported, never asserted (benchmarks/bench_can.py measures it)."""

from __future__ import annotations

import math
import uuid

import pytest

from wmr_hil.bridges.can import CanLink
from wmr_hil.run.loop import run_realtime
from wmr_hil.control.metrics import MetricsAccumulator

from test_can_link import DT, INITIAL, ROBOT, case2_like, controller  # noqa: E402  (same folder)

pytestmark = [pytest.mark.can, pytest.mark.slow]


def test_wall_clock_run_loses_no_frame():
    link = CanLink(ROBOT, INITIAL, DT, plant="reference", mode="wall",
                   channel=f"wmr-wall-{uuid.uuid4().hex[:6]}")
    met = MetricsAccumulator(1.0, 10.0, 3.0)
    # a generous watchdog: this machine may be shared; freshness is checked by counters below
    # (and the node's plant lag, generous too; a loaded host missing most deadlines for a
    # second is not stopped here: the counters are judged, the host stop is test_plant_lag's)
    res = run_realtime(link, controller(), case2_like(3.0), DT, 10.0, met,
                       handle_signals=False, watchdog_timeout_s=1.0, max_plant_lag_s=1.0,
                       max_missed_fraction=None)
    st = link.stats()
    print("timing", res.timing, "\ncan", st)
    assert res.completed
    assert st["lost"] == 0 and st["incomplete"] == 0 and st["stale"] == 0
    assert st["bad_payload"] == st["bad_length"] == st["unknown_id"] == st["error_frames"] == 0
    # every command cycle was answered, without a gap in the SYNC counter (the node may be
    # stopped before it reads the very last SYNC: its answer would come after the run anyway)
    # (a node that fell behind on a starved host still has as many SYNCs queued as the
    # plant lag measured in cycles: 4147 of 4150 at 33 ms worst lag, load 5-7)
    behind = math.ceil(res.timing["worst_plant_lag_ms"] * 1e-3 / DT)
    assert res.ticks - 1 - behind <= st["node"]["steps"] <= res.ticks
    assert st["node"].get("sync_gaps", 0) == 0
    # the initial feedback + every answer drained (the last may arrive after the last exchange)
    assert st["node"]["steps"] <= st["measurements"] <= st["node"]["steps"] + 1
    assert res.timing["ticks"] == res.ticks
    # the node answered every SYNC it took: its plant kept up with the cycles sent
    assert res.timing["worst_plant_lag_ms"] <= 1e3 and res.timing["real_time_factor"] > 0.9
