"""Real-time supervision over the real-drive profiles (issue 20): a simulated drive that
steps slower than the clock (``sim.misbehave = "slow@N"``: each step takes N ms) falls
behind the wall clock; the loop's plant-lag bound stops the run naming the lag, zero torque
commanded last. Without the bound the same run would "complete" on a plant far behind.
ODrive axes run on their own clock: their plant's time is real time, what falls behind is
their reports, so the lag there is the age of the latest feedback (stale exchanges)."""

from __future__ import annotations

import pytest

from wmr_hil.exceptions import LinkTimeoutError
from wmr_hil.run.loop import run_realtime
from wmr_hil.control.metrics import MetricsAccumulator

from drives_helpers import DT, Listener, make_link  # noqa: E402
from test_can_link import case2_like, controller  # noqa: E402
from test_drives_link import bus_of  # noqa: E402
from test_drives_senders import zero_torque_last  # noqa: E402

pytestmark = [pytest.mark.can, pytest.mark.slow]

BOUND_S = 0.1


@pytest.mark.parametrize("profile", ["cia402"])
def test_a_drive_slower_than_the_clock_is_a_plant_lag_stop(tmp_path, profile):
    # 4 ms per step at a 1 ms period: the plant at about a quarter of real time
    link = make_link(tmp_path, profile, mode="wall",
                     sections={profile: {"heartbeat_timeout_s": 1.0},
                               "sim": {"misbehave": {"left": "slow@4"}}})
    lis = Listener(bus_of(link))
    met = MetricsAccumulator(0.2, 3.0, 1.5)
    with pytest.raises(LinkTimeoutError) as ei:
        run_realtime(link, controller(), case2_like(1.5), DT, 3.0, met, handle_signals=False,
                     watchdog_timeout_s=1.0, max_plant_lag_s=BOUND_S)
    frames = lis.drain()
    res = ei.value.result
    msg = str(ei.value)
    print(msg, res.timing)
    assert msg.startswith(f"plant lag: '{link.name}' is ") and f"max_plant_lag_s = {BOUND_S} s" in msg
    lag_ms = float(msg.split(" is ")[1].split(" ms")[0])
    assert lag_ms > BOUND_S * 1e3 and res.timing["worst_plant_lag_ms"] == pytest.approx(lag_ms, abs=0.05)
    # the lag grows by about 3 ms per 4 ms of wall time: the stop well before the end
    assert not res.completed and res.ticks < 2000
    assert res.timing["real_time_factor"] < 0.9
    assert zero_torque_last(profile, frames)


def test_odrive_axes_slower_than_their_rate_are_late_reports_not_a_lagging_plant(tmp_path):
    link = make_link(tmp_path, "odrive", mode="wall",
                     sections={"odrive": {"heartbeat_timeout_s": 1.0},
                               "sim": {"misbehave": {"left": "slow@4"}}})
    met = MetricsAccumulator(0.2, 1.0, 0.5)
    res = run_realtime(link, controller(), case2_like(0.5), DT, 1.0, met, handle_signals=False,
                       watchdog_timeout_s=1.0, max_plant_lag_s=BOUND_S, max_missed_fraction=None)
    st = link.stats()
    print(res.timing, st)
    assert res.completed
    # one report per 4 ms or more at a 1 ms period: most exchanges return the last one
    assert st["stale_exchanges"] > res.ticks / 2
    assert 0.0 < res.timing["worst_plant_lag_ms"] < BOUND_S * 1e3
