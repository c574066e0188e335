"""The loop in virtual time: a scripted clock proves overruns, missed slots, the watchdog
and the safe stop deterministically (nothing sleeps)."""

import os
import signal
import warnings

import pytest

from conftest import SCENARIOS, run_cli
from wmr_hil.run.clock import ScriptedClock, VirtualClock, WallClock
from wmr_hil.control.controllers import Controller
from wmr_hil.exceptions import LinkOperationError, LinkTimeoutError, RunStopped
from wmr_hil.run.loop import run_loop
from wmr_hil.seam.reference import ReferencePlantLink
from wmr_hil.run.recording import Recorder, load_recording
from wmr_hil.run.runner import build_metrics

P = 1_000_000  # 1 kHz period in ns


class ClockedLink(ReferencePlantLink):
    """Reference plant that takes ``compute_ns`` of (scripted) time per exchange, records
    what it is told, and can go silent (stale) or fail from a given exchange on."""

    def __init__(self, sc, clock=None, compute_ns=0, stale_from=None, fail_at=None):
        super().__init__(sc.robot, sc.initial, sc.rk4_step_s)
        self.clock, self.compute_ns = clock, compute_ns
        self.stale_from, self.fail_at = stale_from, fail_at
        self.commands, self.dts = [], []
        self.n = 0
        self.last = None

    def exchange(self, tl, tr, dt):
        self.n += 1
        self.commands.append((tl, tr))
        self.dts.append(dt)
        if self.clock is not None:
            self.clock.advance(self.compute_ns)
        if self.fail_at is not None and self.n >= self.fail_at:
            raise LinkOperationError("drive reported a fault", t_s=self.plant.t)
        if self.stale_from is not None and self.n >= self.stale_from:
            return self.last  # nothing new arrived
        self.last = super().exchange(tl, tr, dt)
        return self.last

    def command_zero(self):
        self.commands.append((0.0, 0.0))


def _run(sc, link, clock, duration=0.3, rec=None, **kw):
    ctrl = Controller(sc.controller("ftc"), sc.trajectory, sc.dt_s)
    return run_loop(link, ctrl, sc.faults, sc.dt_s, duration, build_metrics(sc), rec,
                    clock=clock, **kw)


def test_on_time_ticks_have_nominal_dt_and_timing(case2):
    clock = ScriptedClock(compute_ns=20_000)
    link = ClockedLink(case2, clock, compute_ns=20_000)
    res = _run(case2, link, clock)
    tm = res.timing
    assert res.completed and res.ticks == 300 and tm["ticks"] == 300
    assert tm["missed_deadlines"] == 0 and tm["missed_rate"] == 0.0
    assert tm["lateness_us"] == {"p50": 0.0, "p99": 0.0, "max": 0.0}
    assert tm["compute_us"]["p50"] == pytest.approx(20.0)
    assert tm["longest_stall_ms"] == pytest.approx(1.0)
    assert link.dts[1:] == pytest.approx([1e-3] * 299)


def test_stall_counts_missed_slots_and_runs_late_tick_with_measured_dt(case2):
    # the wake-up of slot 100 comes 3.5 periods late: slots 100-102 are lost
    clock = ScriptedClock(delays_ns={100: 3 * P + P // 2})
    link = ClockedLink(case2, clock)
    res = _run(case2, link, clock)
    tm = res.timing
    assert tm["missed_deadlines"] == 3
    assert res.ticks == 297  # missed slots are skipped, never queued
    assert tm["missed_rate"] == pytest.approx(3 / 300)
    assert link.dts[100] == pytest.approx(4.5e-3)   # the late tick uses the measured dt
    assert link.dts[101] == pytest.approx(0.5e-3)   # and the next is back on the grid
    assert tm["lateness_us"]["max"] == pytest.approx(500.0)
    assert tm["longest_stall_ms"] == pytest.approx(4.5)


def test_late_but_within_the_slot_is_not_missed(case2):
    clock = ScriptedClock(delays_ns={k: P // 3 for k in range(50, 60)})
    res = _run(case2, ClockedLink(case2, clock), clock)
    assert res.timing["missed_deadlines"] == 0 and res.ticks == 300
    assert res.timing["lateness_us"]["max"] == pytest.approx(333.333)


def test_watchdog_trips_on_stale_measurements(case2, tmp_path):
    clock = ScriptedClock()
    link = ClockedLink(case2, clock, stale_from=50)
    rec = Recorder(tmp_path, "wd", {})
    with pytest.raises(LinkTimeoutError, match="watchdog: no fresh measurement") as ei:
        _run(case2, link, clock, rec=rec, watchdog_timeout_s=0.02)
    res = ei.value.result
    # the last fresh measurement came back from exchange 49 (tick 48, at 48 ms); tick 69
    # (at 69 ms) is the first whose exchange leaves it more than 20 ms old: it trips
    # after its exchange, so ticks 0..69 ran
    assert res.ticks == 70
    assert link.commands[-1] == (0.0, 0.0)
    meta, cols = load_recording(tmp_path / "wd.csv")
    assert len(cols["t_s"]) == res.ticks + 1 and "watchdog" in meta["result"]["stop_reason"]
    assert cols["tau_left_nm"][-1] == cols["tau_right_nm"][-1] == 0.0  # the safe stop, last


def test_link_error_stops_safely(case2, tmp_path):
    clock = ScriptedClock()
    link = ClockedLink(case2, clock, fail_at=120)
    rec = Recorder(tmp_path, "le", {})
    with pytest.raises(LinkOperationError, match="drive reported a fault"):
        _run(case2, link, clock, rec=rec)
    assert link.commands[-1] == (0.0, 0.0)
    meta, cols = load_recording(tmp_path / "le.csv")
    assert len(cols["t_s"]) == 121 and not meta["result"]["completed"]
    assert cols["tau_left_applied_nm"][-1] == cols["tau_right_applied_nm"][-1] == 0.0


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("clock_kind", ["virtual", "scripted"])
def test_signal_mid_run_is_a_safe_stop(case2, tmp_path, sig, clock_kind):
    clock = VirtualClock() if clock_kind == "virtual" else ScriptedClock()
    link = ClockedLink(case2, clock if clock_kind == "scripted" else None)
    rec = Recorder(tmp_path, "sig", {})

    def deliver(k, t):
        if k == 150:
            os.kill(os.getpid(), sig)

    old = signal.getsignal(sig)
    with pytest.raises(RunStopped, match=signal.Signals(sig).name) as ei:
        _run(case2, link, clock, rec=rec, on_tick=deliver, handle_signals=True)
    assert signal.getsignal(sig) is old  # handlers restored
    res = ei.value.result
    assert res.ticks == 151  # the tick in flight completes, the next one stops
    assert link.commands[-1] == (0.0, 0.0)  # zero torque is the last thing on the link
    meta, cols = load_recording(tmp_path / "sig.csv")
    assert len(cols["t_s"]) == 152  # 151 ticks, then zero torque
    assert cols["tau_left_nm"][-1] == cols["tau_right_nm"][-1] == 0.0
    assert signal.Signals(sig).name in meta["result"]["stop_reason"]


def test_virtual_and_scripted_wall_give_the_same_run_when_on_time(case2):
    a = _run(case2, ClockedLink(case2), VirtualClock(), duration=1.0)
    clock = ScriptedClock()
    b = _run(case2, ClockedLink(case2, clock), clock, duration=1.0)
    assert a.ticks == b.ticks == 1000
    for k in ("rmse_x_m", "rmse_y_m", "max_position_error_m"):
        assert a.metrics[k] == b.metrics[k]


def test_realtime_privileges_fall_back_with_a_warning(monkeypatch):
    def deny(*a):
        raise PermissionError("Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", deny)
    monkeypatch.setattr(os, "sched_setaffinity", deny)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        clock = WallClock(rt_priority=50, cpu=0)
    msgs = " ".join(str(x.message) for x in w)
    assert "SCHED_FIFO" in msgs and "affinity" in msgs
    assert clock.realtime == {"sched_fifo": False, "cpu": None}


@pytest.mark.fmu
def test_realtime_cli_reports_timing(tmp_path):
    """A short wall-clock run through the CLI: shape of the JSON only, no timing asserted."""
    import json
    code, out, err = run_cli("run", str(SCENARIOS / "case1.toml"), "--realtime",
                             "--duration", "0.1", "--json", str(tmp_path / "rt.json"))
    assert code == 0, err
    doc = json.loads((tmp_path / "rt.json").read_text())
    tm = doc["timing"]
    assert set(tm) >= {"lateness_us", "compute_us", "ticks", "missed_deadlines", "missed_rate",
                       "longest_stall_ms"}
    assert set(tm["lateness_us"]) == {"p50", "p99", "max"}
    assert tm["ticks"] + tm["missed_deadlines"] == 100
    assert "timing:" in out


def test_a_stall_of_the_loop_itself_does_not_trip_the_watchdog(case2):
    """The host pausing the loop for 150 ms (longer than the 100 ms watchdog) is counted
    as missed slots; the link answers fresh at once, so the run goes on."""
    clock = ScriptedClock(delays_ns={100: 150 * P})
    res = _run(case2, ClockedLink(case2, clock), clock, watchdog_timeout_s=0.1)
    assert res.completed and res.timing["missed_deadlines"] == 150
    assert res.timing["longest_stall_ms"] == pytest.approx(151.0)
