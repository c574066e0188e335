"""Sending a campaign's runs to the cluster in batches, and waiting for them with a bound.

- **Batches.** The first runs go one per task (one per worker), which measures how long a
  run takes here; then each task carries about ``batch_target_s`` of runs (at most
  :data:`MAX_BATCH`, and at most an equal share of what is left, so the last tasks end
  together). Two tasks per worker are kept submitted, so a worker that finishes one finds
  the next already queued at the scheduler: the client's own work (writing rows) is off
  the critical path. One scheduler round trip per batch instead of per run.
- **A batch that fails as a whole** (its worker died: ``KilledWorker``; or it overran) is
  split: its runs go back, each as a task of its own, so a crash or a hang is charged to
  the one run that caused it; the others run again (runs are deterministic).
- **Wall-time limit.** A run stops itself at its limit (see
  :func:`~wmr_hil.campaign.task.run_variant`). A task still running
  ``hard_grace_s`` past the sum of its runs' limits did not (a hang inside a plant's
  C code): it is cancelled, its worker restarted, and its run's row says ``timeout``.
- **No unbounded wait.** While runs wait, the scheduler is asked every :data:`WATCH_S`
  which workers there are and what they run. No worker, or no run running anywhere, for
  ``idle_timeout_s`` ends the campaign with a message (the finished rows are kept;
  ``--resume`` runs the rest). Workers joining and leaving are reported as they do.
"""

from __future__ import annotations

import collections
import statistics
import time
from typing import Any, Callable, TextIO

from wmr_hil.campaign.task import STATUS_CRASHED, STATUS_ERROR, STATUS_TIMEOUT, failed_row, run_batch

#: how often the client looks for finished tasks and for a stop request [s]
POLL_S = 0.05
#: how often the scheduler is asked about workers and running tasks [s]
WATCH_S = 1.0
#: the most runs in one task
MAX_BATCH = 64
#: tasks kept submitted per worker
IN_FLIGHT_PER_WORKER = 2


def crash_text(exc: BaseException) -> str:
    last = getattr(getattr(exc, "last_worker", None), "address", None)
    tries = getattr(exc, "allowed_failures", None)
    what = f"its worker process died {tries + 1} times running it" if tries is not None else "its worker died"
    return f"{type(exc).__name__}: {what}" + (f" (last on {last})" if last else "")


class Dispatcher:
    """One session's runs on one client: submit in batches, collect rows, watch the bound."""

    def __init__(self, client: Any, name: str, pending: list[dict[str, Any]], *, batch_target_s: float,
                 idle_timeout_s: float, on_row: Callable[[dict[str, Any]], None], stream: TextIO,
                 workers: set[str], hard_grace_s: float = 30.0):
        from distributed import as_completed

        self.client = client
        self.name = name
        self.queue: collections.deque = collections.deque((v, False) for v in pending)
        self.batch_target_s = batch_target_s
        self.idle_timeout_s = idle_timeout_s
        self.hard_grace_s = hard_grace_s
        self.on_row = on_row
        self.stream = stream
        self.workers = set(workers)
        self.in_flight: dict[str, tuple[Any, list[dict[str, Any]]]] = {}
        self.running_since: dict[str, tuple[float, str]] = {}
        self.walls: list[float] = []
        self.ac = as_completed([], with_results=True, raise_errors=False)
        self._n = 0
        self._last_busy = time.monotonic()
        self._next_watch = 0.0
        #: why the campaign ended early (no worker, idle), else None
        self.stalled: str | None = None
        self.tasks = 0
        self.split = 0
        #: runs whose task the cluster cancelled (it is gone): no row, --resume runs them
        self.lost: list[dict[str, Any]] = []

    # -- submitting ----------------------------------------------------------------------
    def batch_size(self) -> int:
        if not self.walls or self.batch_target_s <= 0:
            return 1
        run_s = statistics.median(self.walls[-50:])
        share = len(self.queue) // (IN_FLIGHT_PER_WORKER * max(1, len(self.workers)))
        return max(1, min(MAX_BATCH, round(self.batch_target_s / max(run_s, 1e-3)), share))

    def submit(self) -> None:
        room = IN_FLIGHT_PER_WORKER * max(1, len(self.workers)) - len(self.in_flight)
        while room > 0 and self.queue:
            size = self.batch_size()
            vs: list[dict[str, Any]] = []
            while self.queue and len(vs) < size:
                v, alone = self.queue[0]
                if alone and vs:
                    break
                self.queue.popleft()
                vs.append(v)
                if alone:
                    break
            self._n += 1
            key = f"wmr-hil-{self.name}-{self._n:06d}-{vs[0]['run_id']}"
            fut = self.client.submit(run_batch, vs, key=key, retries=0, pure=False)
            self.in_flight[fut.key] = (fut, vs)
            self.ac.add(fut)
            self.tasks += 1
            room -= 1

    def _requeue_alone(self, vs: list[dict[str, Any]]) -> None:
        self.split += 1
        self.queue.extendleft((v, True) for v in reversed(vs))

    # -- collecting ----------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return not self.queue and not self.in_flight

    def missing(self) -> list[dict[str, Any]]:
        return [v for v, _ in self.queue] + [v for _, vs in self.in_flight.values() for v in vs] + self.lost

    def step(self) -> None:
        """Submit what there is room for, handle the finished tasks, watch the bound."""
        from distributed.scheduler import KilledWorker

        self.submit()
        now = time.monotonic()
        if now >= self._next_watch:
            self._next_watch = now + WATCH_S
            self.watch(now)
        if not self.ac.has_ready():
            time.sleep(POLL_S)
            return
        for fut, result in self.ac.next_batch(block=False):
            got = self.in_flight.get(fut.key)
            if got is None:  # cancelled by the watch (overran): handled there
                continue
            vs = got[1]
            if isinstance(result, list):  # run_batch's rows
                rows = result
            elif isinstance(result, tuple) and len(result) == 3 and isinstance(result[1], BaseException):
                exc = result[1]
                if len(vs) > 1:  # the whole batch failed: find the run that did it
                    self._forget(fut)
                    self._requeue_alone(vs)
                    continue
                rows = [failed_row(vs[0], STATUS_CRASHED, crash_text(exc)) if isinstance(exc, KilledWorker)
                        else failed_row(vs[0], STATUS_ERROR, f"{type(exc).__name__}: {exc}")]
            elif fut.status in ("pending", "lost"):
                # its result was on a worker that died before it was gathered: dask runs
                # it again elsewhere; wait for that
                self.ac.add(fut)
                continue
            else:  # cancelled (the cluster is gone): no row, --resume runs it
                self._forget(fut)
                self.lost += vs
                continue
            self._forget(fut)
            self._last_busy = time.monotonic()
            for row in rows:
                if row.get("wall_s") is not None:
                    self.walls.append(row["wall_s"])
                self.on_row(row)

    def _forget(self, fut: Any) -> None:
        self.in_flight.pop(fut.key, None)
        self.running_since.pop(fut.key, None)
        try:
            fut.release()
        except Exception:  # noqa: BLE001 - the client may be closing
            pass

    # -- the bound -------------------------------------------------------------------------
    def watch(self, now: float) -> None:
        try:
            processing = self.client.processing()
        except Exception as exc:  # noqa: BLE001 - the scheduler is gone: nothing will finish
            self.stalled = f"the scheduler does not answer ({type(exc).__name__}: {exc})"
            return
        workers = set(processing)
        for w in sorted(workers - self.workers):
            print(f"worker joined: {w} ({len(workers)} now)", file=self.stream, flush=True)
        for w in sorted(self.workers - workers):
            print(f"worker left: {w} ({len(workers)} now)", file=self.stream, flush=True)
        self.workers = workers
        running = {k: w for w, keys in processing.items() for k in keys if k in self.in_flight}
        if running:
            self._last_busy = now
        for k, w in running.items():
            since = self.running_since.setdefault(k, (now, w))
            if since[1] != w:  # retried on another worker
                self.running_since[k] = since = (now, w)
            fut, vs = self.in_flight[k]
            limit = sum(v.get("timeout_s") or 0.0 for v in vs) + self.hard_grace_s
            if all(v.get("timeout_s") for v in vs) and now - since[0] > limit:
                self._overran(fut, vs, w, now - since[0])
        idle = now - self._last_busy
        if not self.done and idle >= self.idle_timeout_s:
            self.stalled = (f"no worker connected for {idle:.0f} s" if not workers else
                            f"{len(workers)} worker(s) connected, but none ran a run for {idle:.0f} s")

    def _overran(self, fut: Any, vs: list[dict[str, Any]], worker: str, elapsed: float) -> None:
        print(f"a task of {len(vs)} run(s) has run {elapsed:.0f} s on {worker}, past its runs' "
              f"wall-time limits: cancelling it and restarting that worker", file=self.stream, flush=True)
        try:
            self.client.cancel([fut], force=True)
        except Exception:  # noqa: BLE001
            pass
        self._forget(fut)
        try:  # a run hung inside a plant's C code holds the worker's only thread
            self.client.restart_workers([worker], timeout=30, raise_for_error=False)
        except Exception as exc:  # noqa: BLE001 - the idle bound ends the campaign then
            print(f"warning: could not restart {worker}: {type(exc).__name__}: {exc}", file=self.stream)
        if len(vs) > 1:
            self._requeue_alone(vs)
            return
        v = vs[0]
        self._last_busy = time.monotonic()
        self.on_row(failed_row(v, STATUS_TIMEOUT, f"wall-time limit: the run took more than "
                                                  f"{v['timeout_s']:g} s and did not stop itself "
                                                  f"({elapsed:.0f} s); its worker was restarted"))
