"""10 s wall-clock runs at 1 kHz over each real-drive profile on the virtual bus: no cycle
lost (by counters; timing is reported, never asserted: benchmarks/bench_drives.py)."""

from __future__ import annotations

import math

import pytest

from wmr_hil.run.loop import run_realtime
from wmr_hil.control.metrics import MetricsAccumulator

from drives_helpers import DT, PROFILES, make_link  # noqa: E402
from test_can_link import case2_like, controller  # noqa: E402

pytestmark = [pytest.mark.can, pytest.mark.slow]


@pytest.mark.parametrize("profile", PROFILES)
def test_wall_clock_run_loses_no_cycle(tmp_path, profile):
    # generous heartbeat consumer and watchdog: this machine is shared (3-6x slower, jittery)
    link = make_link(tmp_path, profile, mode="wall", sections={profile: {"heartbeat_timeout_s": 1.0}})
    met = MetricsAccumulator(1.0, 10.0, 3.0)
    # a generous watchdog: this machine is shared; freshness is checked by counters below
    # and a generous plant-lag bound: a drive thread starved for a while answers its SYNCs
    # late, in a burst (lateness, not a second sender: senders.wall_cap); the lag is printed.
    # What is checked here is the counters, not the host: a loaded host that misses most
    # deadlines for a second is not stopped (that stop: tests/run/test_plant_lag.py)
    res = run_realtime(link, controller(), case2_like(3.0), DT, 10.0, met,
                       handle_signals=False, watchdog_timeout_s=1.0, max_plant_lag_s=1.0,
                       max_missed_fraction=None)
    st = link.stats()
    node = st["node"]
    print("timing", res.timing, "\ncan", st)
    assert res.completed and res.timing["ticks"] == res.ticks
    assert res.timing["worst_plant_lag_ms"] <= 1e3 and res.timing["real_time_factor"] > 0.9
    assert st["bad_payload"] == st["bad_length"] == st["unknown_id"] == st["error_frames"] == 0
    assert st["stale"] == 0 and st["timeouts"] == 0
    assert st["lost"] == 0  # the pose counter of every cycle followed the one before
    if profile == "cia402":
        # every SYNC the drives took was answered and its answer used (the counters above
        # say no cycle was missed); the last few SYNCs may still be queued at the drives, or
        # their answers in flight, when the run ends and the link stops them; and the safe
        # stop's frames carry SYNCs of their own after the last tick (zero torque from the
        # fault layer's and the link's shutdown, then stop's torque 0 and power-stage off:
        # up to 4), which drives that keep up take too (9856 of 9855 ticks seen); drives
        # that fell behind on a starved host still have as many SYNCs queued as the plant
        # lag measured in cycles (CI, loaded: 3737 of 3758 ticks, worst lag 71 ms)
        behind = math.ceil(res.timing["worst_plant_lag_ms"] * 1e-3 / DT)
        assert res.ticks - 3 - behind <= node["syncs"] <= res.ticks + 4
        # answers are drained at the start of the next tick, so those to the last SYNCs are
        # still in flight when the run ends: how many depends on how far the drive threads
        # lag on this host (CI, loaded: 6 of 9980); a gap anywhere before the tail would
        # break the pose counter's sequence (lost == 0 above), so only the tail is bounded
        assert node["syncs"] - 20 <= st["measurements"] - 1 <= node["syncs"]
    else:
        # every torque pair reached the axes; the axes' own cycles all arrived (counters
        # above), but for those after the last exchange (the axes run until shut down)
        assert node["rx"] >= 2 * res.ticks
        assert node["steps"] - 20 <= st["measurements"] - 1 <= node["steps"]


@pytest.mark.parametrize("profile", PROFILES)
def test_frame_faults_on_the_wall_clock(tmp_path, profile):
    """Frame-level loss and delay through the link's bus wrapper (wall-clock runs): frames
    lost and late, the run goes on; the losses show in the link's counters."""
    from wmr_hil.seam.faults import FaultSpec
    link = make_link(tmp_path, profile, mode="wall", sections={profile: {"heartbeat_timeout_s": 1.0}})
    faults = [FaultSpec("bus", "loss", 0.3, 1.5, probability=0.05, seed=5),
              FaultSpec("bus", "delay", 0.3, 1.5, delay_s=0.002)]
    met = MetricsAccumulator(0.2, 1.5, 0.75)
    res = run_realtime(link, controller(), faults, DT, 1.5, met, handle_signals=False,
                       watchdog_timeout_s=1.0, max_plant_lag_s=1.0, max_missed_fraction=None)
    fc = res.extra["faults"]
    assert res.completed
    assert fc.get("rx_loss", 0) > 0 and fc.get("tx_loss", 0) > 0
    assert link.stats()["lost"] > 0 or link.stats()["stale_exchanges"] > 0
