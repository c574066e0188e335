"""Recording durability, measured on a real process killed with SIGKILL.

The child runs case 2 (1 kHz) through the library with an ``on_tick`` hook that writes
the tick number and its monotonic time into a memory-mapped file (the kernel keeps it
after the kill). After SIGKILL: the rows on disk against the ticks that ran give the rows
lost (at most 10 = 10 ms of the run's time at 1 kHz) and the wall time over which the
lost rows were produced (at most 10 ms). Also: ``.meta.json`` describes the killed run."""

from __future__ import annotations

import json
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

pytestmark = pytest.mark.slow

RING = 1 << 16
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
    run_scenario(sc, "ftc", "reference", record_dir=sys.argv[2], realtime=sys.argv[3] == "wall",
                 duration_s=40.0, on_tick=hook)
""").format(ring=RING)


def kill_once(tmp: Path, mode: str, after_s: float) -> dict:
    tmp.mkdir(parents=True)
    shm = tmp / "ticks.bin"
    shm.write_bytes(b"\xff" * 8 + bytes(8 * RING))
    rec = tmp / "rec"
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(shm), str(rec), mode])
    csv = rec / "case2_ftc_reference.csv"
    deadline = time.monotonic() + 60
    while not (csv.exists() and csv.stat().st_size > 2000):
        assert p.poll() is None and time.monotonic() < deadline, "the run did not start"
        time.sleep(0.01)
    time.sleep(after_s)
    os.kill(p.pid, signal.SIGKILL)
    t_kill = time.monotonic_ns()
    p.wait()
    with open(shm, "rb") as f:
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        last_tick = struct.unpack_from("<q", mm, 0)[0]
        ring = lambda k: struct.unpack_from("<q", mm, 8 + 8 * (k % RING))[0]  # noqa: E731
        text = csv.read_bytes()
        complete = text[: text.rfind(b"\n") + 1].decode().splitlines()[1:]
        on_disk = len(complete)
        assert complete, "nothing on disk"
        last_t = float(complete[-1].split(",")[0])
        # rows 0..on_disk-1 are ticks 0..on_disk-1; tick last_tick's row may or may not exist
        lost_rows = last_tick + 1 - on_disk
        assert 0 <= lost_rows < RING
        span_ns = ring(last_tick) - ring(on_disk) if lost_rows > 0 else 0
        since_last_ns = t_kill - ring(last_tick)
        mm.close()
    meta = json.loads((rec / "case2_ftc_reference.meta.json").read_text())
    return {"mode": mode, "ticks": last_tick + 1, "on_disk": on_disk, "lost_rows": lost_rows,
            "lost_run_time_ms": lost_rows * 1.0, "lost_wall_span_ms": span_ns / 1e6,
            "kill_after_last_tick_ms": since_last_ns / 1e6, "last_t_s": last_t, "meta": meta}


@pytest.mark.parametrize("mode, kills", [("wall", 6), ("lockstep", 4)])
def test_sigkill_loses_at_most_10_ms_of_rows(tmp_path, mode, kills):
    rnd = random.Random(13)
    worst = None
    for i in range(kills):
        r = kill_once(tmp_path / f"k{i}", mode, rnd.uniform(0.2, 1.2))
        print(f"\nSIGKILL {mode} #{i}: {r['ticks']} ticks ran, {r['on_disk']} rows on disk, "
              f"lost {r['lost_rows']} rows = {r['lost_run_time_ms']:.1f} ms of the run, produced over "
              f"{r['lost_wall_span_ms']:.2f} ms of wall time")
        assert r["lost_rows"] <= 10, r
        assert r["lost_wall_span_ms"] <= 10.0, r
        worst = r if worst is None or r["lost_rows"] > worst["lost_rows"] else worst
        meta = r["meta"]  # written at the start: the killed run still describes itself
        assert meta["status"] == "running" and meta["scenario"]["name"] == "case2"
        assert meta["controller"]["name"] == "ftc" and meta["dt_s"] == 0.001
        assert meta["columns"][0] == "t_s" and meta["run"]["realtime"] == (mode == "wall")
    print(f"worst {mode}: {worst['lost_rows']} rows, {worst['lost_wall_span_ms']:.2f} ms wall")
