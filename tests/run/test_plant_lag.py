"""Real-time supervision on the wall clock (issue 20), in scripted time (nothing sleeps): a
plant whose time falls behind the wall clock is a stop naming the lag, a host that misses
most deadlines is a stop naming the host, and a plant that keeps up reports its real-time
factor. The CAN drives' own plant time: tests/bridges/can/test_drives_lag.py."""

import math

import pytest

from wmr_hil.run.clock import ScriptedClock
from wmr_hil.exceptions import LinkTimeoutError, RunStopped

from test_loop import P, ClockedLink, _run  # noqa: E402


class SlowPlantLink(ClockedLink):
    """A wall-clock plant that advances ``rate`` seconds of its own time per second it is
    given (a drive or node stepping slower than the clock); it tells its time."""

    time_mode = "wall"

    def __init__(self, sc, clock, rate):
        super().__init__(sc, clock)
        self.rate = rate
        self.plant_t = 0.0

    def exchange(self, tl, tr, dt):
        self.plant_t += self.rate * dt
        return super().exchange(tl, tr, dt)

    def plant_time_s(self):
        return self.plant_t


def test_a_plant_slower_than_the_clock_stops_naming_the_lag(case2):
    clock = ScriptedClock()
    rate, bound = 0.5, 0.05
    link = SlowPlantLink(case2, clock, rate)
    with pytest.raises(LinkTimeoutError) as ei:
        _run(case2, link, clock, duration=2.0, max_plant_lag_s=bound)
    res = ei.value.result
    # after tick j (at wall time j dt) the plant is at (j + 1) rate dt: the lag first passes
    # the bound at the first such j (the loop's own arithmetic, replayed)
    dt, period = case2.dt_s, int(round(case2.dt_s * 1e9))
    j, pt = 0, rate * dt
    while (j * period) * 1e-9 - pt <= bound:
        j += 1
        pt += rate * dt
    assert abs(j - (bound + rate * dt) / ((1 - rate) * dt)) <= 1  # the closed form
    assert res.ticks == j + 1 and not res.completed
    msg = str(ei.value)
    assert msg.startswith(f"plant lag: '{link.name}' is ") and "max_plant_lag_s = 0.05 s" in msg
    assert link.commands[-1] == (0.0, 0.0)  # the safe stop: zero torque last
    assert res.timing["worst_plant_lag_ms"] > bound * 1e3
    assert res.timing["real_time_factor"] == pytest.approx(rate, rel=0.05)


def test_a_plant_that_keeps_up_completes_with_its_real_time_factor(case2):
    clock = ScriptedClock()
    link = SlowPlantLink(case2, clock, 1.0)
    res = _run(case2, link, clock, duration=0.3, max_plant_lag_s=0.05)
    assert res.completed
    # the measurement after the step: the plant one step ahead of the tick's wall time
    assert res.timing["worst_plant_lag_ms"] == pytest.approx(-case2.dt_s * 1e3, abs=1e-9)
    assert res.timing["real_time_factor"] > 1.0


def test_without_the_bound_a_lagging_plant_runs_to_the_end(case2):
    clock = ScriptedClock()
    res = _run(case2, SlowPlantLink(case2, clock, 0.5), clock, duration=0.3, max_plant_lag_s=None)
    assert res.completed and "real_time_factor" not in res.timing


def test_a_host_too_slow_for_the_period_stops_naming_the_host(case2):
    """Each tick takes 2.5 periods: two of every three deadlines are missed; the stop comes
    as soon as more than half of the first second's deadlines are."""
    clock = ScriptedClock()
    link = ClockedLink(case2, clock, compute_ns=int(2.5 * P))
    with pytest.raises(RunStopped) as ei:
        _run(case2, link, clock, duration=3.0, max_missed_fraction=0.5)
    res = ei.value.result
    assert "host too slow for the period" in str(ei.value) and "max_missed_fraction = 0.5" in str(ei.value)
    assert res.timing["missed_deadlines"] == 501 and not res.completed
    assert link.commands[-1] == (0.0, 0.0)


def test_a_bad_bound_is_refused_by_name(case2):
    with pytest.raises(ValueError, match="max_plant_lag_s: must be a finite number > 0"):
        _run(case2, ClockedLink(case2), ScriptedClock(), max_plant_lag_s=-1.0)
