"""The tick's cost with and without the live view (``--live``), in the same run.

    .venv/bin/python benchmarks/bench_live.py [--duration 5] [--repeat 3]

Each configuration runs case 1 with ``ftc`` on the reference plant in lockstep (so the
figure is compute per tick, not sleep) for ``--duration`` s of run time; configurations
alternate, ``--repeat`` rounds, and the median wall time per tick is printed:

- ``bare``: no recording, no live view (the baseline);
- ``live, no viewer``: the Foxglove WebSocket server running, nobody connected;
- ``live, viewer``: a client (``websockets``) subscribed to every channel, reading;
- ``csv``, ``csv + live, viewer``: the same beside a CSV recording;
- ``foxglove file``: ``--format foxglove`` (CSV + the Foxglove MCAP, every row), for scale.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
import multiprocessing as mp
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from wmr_hil.config.scenario import load_scenario  # noqa: E402
from wmr_hil.resources import resolve_scenario  # noqa: E402
from wmr_hil.run.live import LiveView  # noqa: E402
from wmr_hil.run.runner import run_scenario  # noqa: E402


class Viewer:
    """A websockets client in its own process (not competing for this one's GIL),
    subscribed to every channel of ``url``, counting the messages it receives."""

    def __init__(self, url: str):
        ctx = mp.get_context("spawn")
        self.count, self.ready, self.stop = ctx.Value("q", 0), ctx.Event(), ctx.Event()
        self.proc = ctx.Process(target=_viewer, args=(url, self.count, self.ready, self.stop),
                                daemon=True)

    def start(self) -> None:
        self.proc.start()

    def join(self, timeout: float) -> None:
        self.stop.set()
        self.proc.join(timeout)
        if self.proc.is_alive():
            self.proc.kill()


def _viewer(url, count, ready, stop) -> None:
    asyncio.run(_viewer_main(url, count, ready, stop))


async def _viewer_main(url, count, ready, stop) -> None:
    import websockets
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                  max_size=None) as ws:
        chans = []
        while not stop.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.2)
            except asyncio.TimeoutError:
                continue
            if isinstance(frame, str):
                doc = json.loads(frame)
                if doc.get("op") == "advertise":
                    chans += [c["id"] for c in doc["channels"]]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c, "channelId": c} for c in chans]}))
                    ready.set()
            else:
                with count.get_lock():
                    count.value += 1


def publish_cost_us(sc, n: int = 400) -> tuple[float, float]:
    """p50 and max of one FoxgloveStream.write (a row to all channels) with a viewer."""
    from wmr_hil.run.recording import COLUMNS
    lv = LiveView(0, sc.as_dict(), sc.dt_s)
    v = Viewer(lv.url)
    v.start()
    v.ready.wait(20)
    time.sleep(0.3)
    row = tuple(float(i % 7) * 0.1 for i in range(len(COLUMNS)))
    out = []
    for k in range(n):
        r = (k * 0.02,) + row[1:]
        t0 = time.perf_counter_ns()
        lv.stream.write(r)
        out.append((time.perf_counter_ns() - t0) / 1e3)
    v.join(5)
    lv.close()
    out.sort()
    return out[len(out) // 2], out[-1]


def one(sc, duration: float, record: str | None, fmt: str, live: LiveView | None) -> tuple[float, float]:
    """(wall, this thread's CPU) per tick [us]: the CPU time is the cost on the tick's path
    (the SDK's encoder and sender threads and the viewer are not in it); the wall time
    includes what a loaded host takes away."""
    opts = {"live": live} if live is not None else {}
    t0, c0 = time.perf_counter(), time.thread_time()
    res = run_scenario(sc, "ftc", "reference", None, record, duration_s=duration,
                       record_format=fmt, **opts)
    return ((time.perf_counter() - t0) / res.ticks * 1e6,
            (time.thread_time() - c0) / res.ticks * 1e6)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    sc = load_scenario(resolve_scenario("case1"))
    tmp = tempfile.mkdtemp(prefix="bench_live_")
    times: dict[str, list[float]] = {}
    received = 0
    for _ in range(a.repeat):
        times.setdefault("bare", []).append(one(sc, a.duration, None, "csv", None))
        lv = LiveView(0, sc.as_dict(), sc.dt_s)
        times.setdefault("live, no viewer", []).append(one(sc, a.duration, None, "csv", lv))
        lv.close()
        lv = LiveView(0, sc.as_dict(), sc.dt_s)
        viewer = Viewer(lv.url)
        viewer.start()
        viewer.ready.wait(20)
        time.sleep(0.3)
        times.setdefault("live, viewer", []).append(one(sc, a.duration, None, "csv", lv))
        times.setdefault("csv", []).append(one(sc, a.duration, tmp, "csv", None))
        times.setdefault("csv + live, viewer", []).append(one(sc, a.duration, tmp, "csv", lv))
        time.sleep(0.5)
        received += viewer.count.value
        viewer.join(5)
        lv.close()
        times.setdefault("foxglove file", []).append(one(sc, a.duration, tmp, "foxglove", None))
    wall = {k: statistics.median(w for w, _ in v) for k, v in times.items()}
    cpu = {k: statistics.median(c for _, c in v) for k, v in times.items()}
    print(f"case1 ftc on the reference plant, lockstep, {a.duration:g} s ({int(a.duration * 1000)} "
          f"ticks) x {a.repeat}; load {os.getloadavg()[0]:.2f}; median per tick")
    print(f"{'configuration':<22}{'wall us':>9}{'x bare':>8}{'cpu us':>9}{'x bare':>8}{'+cpu us':>9}")
    for k in times:
        print(f"{k:<22}{wall[k]:>9.1f}{wall[k] / wall['bare']:>8.2f}{cpu[k]:>9.1f}"
              f"{cpu[k] / cpu['bare']:>8.2f}{cpu[k] - cpu['bare']:>9.1f}")
    print(f"viewer received {received} messages over {a.repeat} x 2 live runs")
    p50, mx = publish_cost_us(sc)
    from wmr_hil.run.live import LIVE_RATE_HZ
    print(f"one published row (all channels, a viewer subscribed): p50 {p50:.0f} us, max {mx:.0f} us;"
          f" sent every {round(1 / (LIVE_RATE_HZ * sc.dt_s))} ticks ({LIVE_RATE_HZ:g} Hz)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
