"""The SIGKILL bound on the wall clock (issue 20): rows buffered before a stall of the host
are on disk before the next tick runs, so a kill during that tick loses at most
MAX_LOSS_S of rows produced over at most MAX_LOSS_S of wall time (measured on real CAN
wall-clock processes: tests/run/test_durability_can.py)."""

from wmr_hil.run.clock import ScriptedClock
from wmr_hil.run.recording import MAX_LOSS_S, Recorder

from test_loop import P, ClockedLink, _run  # noqa: E402


def _rows_on_disk(rec):
    text = rec.csv_path.read_text()
    return len(text[: text.rfind("\n") + 1].splitlines()) - 1  # less the header


def test_rows_before_a_stall_are_on_disk_before_the_next_tick(case2, tmp_path):
    stall = int(1.5 * MAX_LOSS_S * 1e9)
    clock = ScriptedClock(delays_ns={5: stall, 40: stall})
    rec = Recorder(tmp_path, "stall", {}, dt_s=case2.dt_s)
    seen = {}

    def on_tick(k, t):  # a SIGKILL here loses the rows not yet on disk
        seen[k] = _rows_on_disk(rec)
    _run(case2, ClockedLink(case2, clock), clock, duration=0.1, rec=rec, on_tick=on_tick,
         max_missed_fraction=None)
    # after each stall every earlier row is on disk as the tick begins
    assert seen[5] == 5 and seen[40] == 40
    # and between stalls at most MAX_LOSS_S of rows wait in memory
    assert all(k - n <= round(MAX_LOSS_S / case2.dt_s) for k, n in seen.items())
    assert P == round(case2.dt_s * 1e9)
