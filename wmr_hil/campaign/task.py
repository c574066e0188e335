"""What a worker does with one variant: build the scenario, run it, return one row.

:func:`run_variant` never raises for a run that fails: the row carries the error, so one
bad run cannot stop a campaign. It runs the same in a Dask worker and in a plain loop.
Plant instances that can be reset between runs (``Link.reusable``, e.g. the FMU link)
are kept per process in a :class:`LinkPool`: one instance per plant configuration,
reset for each run instead of extracted and instantiated again.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import threading
import time
from typing import Any

from wmr_hil.campaign.results import plain_value, result_metrics
from wmr_hil.campaign.schema import TIMING_COLUMNS
from wmr_hil.exceptions import WmrHilError
from wmr_hil.seam.link import Link, link_class, make_link

STATUS_OK, STATUS_STOPPED, STATUS_ERROR, STATUS_CRASHED = "ok", "stopped", "error", "crashed"
#: the run went over its wall-time limit (``timeout_s``): stopped at zero torque, or, when it
#: did not stop itself, abandoned with its worker (restarted)
STATUS_TIMEOUT = "timeout"
#: plant options that come from the scenario, not from the plant's configuration
_PER_RUN = ("robot", "initial", "dt_s", "rk4_step_s")


class LinkPool:
    """Plant links kept between runs, one per (link, options); others made per run."""

    def __init__(self, reuse: bool = True):
        self.reuse = reuse
        self._links: dict[str, Link] = {}
        #: how the last link was obtained: seconds, and whether it was reused
        self.last_s = 0.0
        self.last_reused = False
        self.made = 0
        self.reused = 0

    def factory(self, name: str, **kwargs: Any) -> Link:
        t0 = time.perf_counter()
        self.last_reused = False
        try:
            if not (self.reuse and link_class(name).reusable):
                self.made += 1
                return make_link(name, **kwargs)
            key = json.dumps([name, {k: v for k, v in kwargs.items() if k not in _PER_RUN}],
                             sort_keys=True, default=str)
            link = self._links.get(key)
            per_run = {k: kwargs[k] for k in _PER_RUN if k in kwargs}
            if link is not None:
                if link.rearm(**per_run):
                    self.reused += 1
                    self.last_reused = True
                    return link
                self._links.pop(key)
                link.close()
            link = make_link(name, keep_instance=True, **kwargs)
            self._links[key] = link
            self.made += 1
            return link
        finally:
            self.last_s = time.perf_counter() - t0

    def close(self) -> None:
        links, self._links = list(self._links.values()), {}
        for link in links:
            link.close()


_LOCAL = threading.local()
_ALL: list[LinkPool] = []
_ALL_LOCK = threading.Lock()


def process_pool(reuse: bool = True) -> LinkPool:
    """This worker thread's pool (a Dask worker process keeps it between tasks). One per
    thread: a worker with several threads runs several variants at once, and a plant
    instance serves one run at a time."""
    pools = _LOCAL.__dict__.setdefault("pools", {})
    if reuse not in pools:
        pools[reuse] = LinkPool(reuse)
        with _ALL_LOCK:
            _ALL.append(pools[reuse])
    return pools[reuse]


def close_process_pools() -> None:
    """Free every kept instance of this process (the worker is closing)."""
    with _ALL_LOCK:
        pools = list(_ALL)
        _ALL.clear()
    for pool in pools:
        pool.close()
    _LOCAL.__dict__.pop("pools", None)


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{os.getpid()}"


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds")


def base_row(v: dict[str, Any]) -> dict[str, Any]:
    """The parameter columns of a variant's row."""
    row: dict[str, Any] = {"run_id": v["run_id"], "scenario": v["scenario"], "controller": v["controller"],
                           "plant": v["plant"], "seed": v["seed"], "repeat": v["repeat"]}
    for k, val in v["overrides"].items():
        if k != "seed":
            row[k] = plain_value(val)
    for k, val in v["gains"].items():
        row[f"gains.{k}"] = plain_value(val)
    return row


def failed_row(v: dict[str, Any], status: str, error: str) -> dict[str, Any]:
    row = base_row(v)
    row.update(status=status, error=error, completed=False, ticks=None, stop_reason=None)
    row.update({m: None for m in v.get("metrics") or ()})
    row.update({k: None for k in TIMING_COLUMNS})
    return row


def run_batch(vs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Run several variants in turn (one task, one scheduler round trip) -> their rows."""
    return [run_variant(v) for v in vs]


def run_variant(v: dict[str, Any], pool: LinkPool | None = None) -> dict[str, Any]:
    """Run one variant -> its row (status ok | stopped | error | timeout; never raises for
    the run). ``v["timeout_s"]``: its wall-time limit; past it the loop stops the run at
    its next tick (zero torque commanded, as for Ctrl-C) and the row says timeout."""
    from wmr_hil.run.runner import run_scenario
    from wmr_hil.run.stopping import StopSignals
    from wmr_hil.campaign.variants import build_scenario

    if pool is None:
        pool = process_pool(v.get("reuse", True))
    started = _now()
    t0 = time.perf_counter()
    c0 = time.process_time()  # the worker process's CPU: the run and its event loop's wake-ups
    pool.last_s, pool.last_reused = 0.0, False
    row = base_row(v)
    res = None
    error = None
    stop = StopSignals(enabled=False)  # a flag the timer sets; the loop reads it each tick
    limit = v.get("timeout_s")
    timer = None
    if limit is not None:
        def over() -> None:
            stop.reason = f"wall-time limit: the run took more than {limit:g} s"
        timer = threading.Timer(limit, over)
        timer.daemon = True
        timer.start()
    try:
        sc = build_scenario(v)
        res = run_scenario(sc, v["controller"], v["plant"], v["plant_options"],
                           link_factory=pool.factory, stop=stop)
    except Exception as exc:  # noqa: BLE001 - the row carries it; the campaign goes on
        res = getattr(exc, "result", None)
        error = f"{type(exc).__name__}: {exc}"
        # stopped: the run stopped itself safely after it ran (a link failure, a bus-off);
        # error: it raised anything else (a bug, a refusal before the first tick)
        stopped = isinstance(exc, WmrHilError) and res is not None and res.ticks > 0
    finally:
        if timer is not None:
            timer.cancel()
    metrics: dict[str, Any] = result_metrics(res) if res is not None else {}
    if error is None:
        status = STATUS_OK if res.completed else STATUS_STOPPED
        error = None if res.completed else res.stop_reason
    else:
        status = STATUS_STOPPED if stopped else STATUS_ERROR
    if stop.reason is not None and status != STATUS_OK:
        status = STATUS_TIMEOUT
    row.update(status=status, error=error,
               completed=bool(res.completed) if res is not None else False,
               ticks=res.ticks if res is not None else None,
               stop_reason=res.stop_reason if res is not None else None)
    keep = v.get("metrics")
    row.update({m: metrics.get(m) for m in keep} if keep is not None else metrics)
    row.update(wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0, link_s=pool.last_s, link_reused=pool.last_reused,
               worker=_worker_name(), pid=os.getpid(), started_at=started, finished_at=_now())
    return row
