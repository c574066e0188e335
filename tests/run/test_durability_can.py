"""SIGKILL during a CAN wall-clock run (issue 20), measured on a real process as
tests/run/test_durability.py measures the reference plant: the cia402 and odrive profiles
with their simulated drives in a thread of the killed process, case 2 at 1 kHz. At most 10
rows (10 ms of the run's time) lost, produced over at most 10 ms of wall time; the figures
are printed with the machine's load."""

from __future__ import annotations

import mmap
import os
import random
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from drives_helpers import link_config
from test_durability import RING

pytestmark = [pytest.mark.slow, pytest.mark.can]

CHILD = textwrap.dedent("""
    import mmap, struct, sys, time
    from wmr_hil.config.scenario import load_scenario
    from wmr_hil.resources import resolve_scenario
    from wmr_hil.run.runner import run_scenario
    f = open(sys.argv[1], "r+b")
    mm = mmap.mmap(f.fileno(), 0)
    pack, mono, ring = struct.pack_into, time.monotonic_ns, {ring}
    def hook(k, t):  # before the tick's row is written
        pack("<q", mm, 8 + 8 * (k % ring), mono())
        pack("<q", mm, 0, k)
    sc = load_scenario(resolve_scenario("case2"))
    # the run's supervision generous: what is measured is the recording, on a shared host
    run_scenario(sc, "ftc", "can", {{"link_config": sys.argv[3]}}, record_dir=sys.argv[2],
                 realtime=True, duration_s=40.0, on_tick=hook, watchdog_timeout_s=1.0,
                 max_plant_lag_s=5.0, max_missed_fraction=None)
""").format(ring=RING)


def kill_once(tmp: Path, cfg: Path, after_s: float) -> dict:
    tmp.mkdir(parents=True)
    shm = tmp / "ticks.bin"
    shm.write_bytes(b"\xff" * 8 + bytes(8 * RING))
    rec = tmp / "rec"
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(shm), str(rec), str(cfg)])
    csv = rec / "case2_ftc_can.csv"
    deadline = time.monotonic() + 90
    while not (csv.exists() and csv.stat().st_size > 2000):
        assert p.poll() is None and time.monotonic() < deadline, "the run did not start"
        time.sleep(0.01)
    time.sleep(after_s)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    with open(shm, "rb") as f:
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        last_tick = struct.unpack_from("<q", mm, 0)[0]
        ring = lambda k: struct.unpack_from("<q", mm, 8 + 8 * (k % RING))[0]  # noqa: E731
        text = csv.read_bytes()
        on_disk = len(text[: text.rfind(b"\n") + 1].decode().splitlines()[1:])
        lost = last_tick + 1 - on_disk
        assert 0 <= lost < RING
        span_ns = ring(last_tick) - ring(on_disk) if lost > 0 else 0
        mm.close()
    return {"ticks": last_tick + 1, "on_disk": on_disk, "lost_rows": lost,
            "lost_wall_span_ms": span_ns / 1e6}


@pytest.mark.parametrize("profile", ["cia402", "odrive"])
def test_sigkill_of_a_can_wall_clock_run_loses_at_most_10_ms_of_rows(tmp_path, profile):
    cfg = link_config(tmp_path, profile, link={"mode": "wall", "plant": "reference"},
                      **{profile: {"heartbeat_timeout_s": 1.0}})
    rnd = random.Random(13)
    for i in range(3):
        r = kill_once(tmp_path / f"k{i}", cfg, rnd.uniform(0.2, 1.2))
        print(f"\nSIGKILL {profile} wall #{i} (load {os.getloadavg()[0]:.1f}): {r['ticks']} ticks "
              f"ran, {r['on_disk']} rows on disk, lost {r['lost_rows']} rows, produced over "
              f"{r['lost_wall_span_ms']:.2f} ms of wall time")
        assert r["lost_rows"] <= 10, r
        assert r["lost_wall_span_ms"] <= 10.0, r
