"""Run a campaign's variants on dask.distributed and collect one row per run.

By default an embedded ``LocalCluster`` (worker processes, one thread each, everything on
127.0.0.1) is started and closed here; with ``scheduler`` an existing cluster is used and
nothing else changes. Rows are appended to the results folder as runs finish.

Failures:

- a run that raises is a row with its error (:func:`~wmr_hil.campaign.task.run_variant`
  catches it in the worker); the campaign goes on;
- a worker that dies running a variant (a segfault in an FMU, say) makes the scheduler
  retry that variant on another worker, up to ``distributed.scheduler.allowed-failures``
  times; then dask reports ``KilledWorker``. Runs go in batches (:mod:`.dispatch`); a
  batch that killed its workers is split into single runs, and the single run that kills
  them too has the row ``crashed``: a crash counts against the run that caused it only;
- a run over its wall-time limit stops itself (row ``timeout``); one that does not is
  abandoned with its worker (restarted) and also has the row ``timeout``;
- no worker, or none running a run, for ``idle_timeout_s``: the campaign ends (exit 1),
  the finished rows kept (``--resume`` runs the rest);
- Ctrl-C (SIGINT) or SIGTERM stops (:class:`~wmr_hil.run.stopping.StopSignals`, checked
  between rows, so a stop never lands in the middle of writing one): finished rows are
  written, unfinished runs are cancelled and have no row (``--resume`` runs them).
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from wmr_hil.exceptions import WmrHilError
from wmr_hil.run.stopping import StopSignals
from wmr_hil.campaign.progress import Progress
from wmr_hil.campaign.store import ResultStore
from wmr_hil.campaign.dispatch import Dispatcher
from wmr_hil.campaign.task import close_process_pools

PLUGIN_NAME = "wmr-hil-campaign"


class CampaignError(WmrHilError):
    """The campaign could not run (no dask, no cluster at the address...)."""


def _import_dask():
    try:
        import dask
        import distributed
    except ImportError as exc:  # pragma: no cover - the campaign extra is not installed
        raise CampaignError(f"campaigns need dask.distributed: pip install 'wmr-hil[campaign]' ({exc})") from exc
    return dask, distributed


try:
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:  # pragma: no cover - without the campaign extra, run_campaign says so
    WorkerPlugin = object  # type: ignore[assignment,misc]


class CampaignWorkerPlugin(WorkerPlugin):
    """Per worker process: optionally ignore SIGINT (the embedded cluster's workers share
    the terminal's process group: Ctrl-C is for the campaign, which stops them itself)
    and free the kept plant instances when the worker closes."""

    name = PLUGIN_NAME

    def __init__(self, ignore_sigint: bool = False):
        self.ignore_sigint = ignore_sigint

    def setup(self, worker: Any) -> None:
        if self.ignore_sigint and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker: Any) -> None:
        close_process_pools()


@dataclass
class Outcome:
    out: Path
    total: int
    skipped: int = 0
    counts: dict[str, int] = field(default_factory=dict)
    interrupted: bool = False
    missing: int = 0
    elapsed_s: float = 0.0
    dashboard: str | None = None
    workers: int = 0
    #: starting (or connecting to) the cluster, and from the first submission to the last row [s]
    cluster_start_s: float = 0.0
    running_s: float = 0.0
    #: why the campaign ended before every run had a row (no worker, none running), or None
    stalled: str | None = None
    #: tasks submitted, and batches split into single runs (a crash or a hang in them)
    tasks: int = 0
    split: int = 0
    #: runs without a row that --limit/--only left for another session
    left: int = 0

    @property
    def complete(self) -> bool:
        return not self.interrupted and self.stalled is None and self.missing == 0


def _dashboard(client: Any) -> str | None:
    try:
        link = client.dashboard_link
    except (KeyError, AttributeError, TypeError):
        return None
    return link or None


#: the embedded cluster's event-loop intervals (dask's defaults in the comments)
QUIET_LOOPS = {"distributed.admin.tick.interval": "1s",  # 20ms
               "distributed.worker.memory.monitor-interval": "1s",  # 100ms
               "distributed.admin.system-monitor.interval": "2s",  # 500ms
               "distributed.scheduler.work-stealing": False}  # True


def _start_cluster(campaign: Any, workers: int | None, scheduler: str | None, dashboard: bool,
                   n_pending: int):
    dask, distributed = _import_dask()
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise CampaignError(f"--scheduler: cannot reach a dask scheduler at {scheduler!r}: {exc}") from exc
        return None, client
    n = workers or max(1, min(os.cpu_count() or 1, n_pending))
    cfg = {"distributed.scheduler.allowed-failures": campaign.spec.campaign.allowed_failures,
           "distributed.scheduler.worker-saturation": 1.0,
           # the statistical profiler wakes every 10 ms in each worker to walk the stacks of
           # its threads, taking the GIL from the run; it feeds only the dashboard's profile
           # page, so it runs only when the dashboard is asked for
           "distributed.worker.profile.enabled": bool(dashboard),
           # every wake-up of a server's event loop takes the GIL from the run beside it (the
           # worker's, and the scheduler's in this process, where the rows are written):
           # the loop-blocked watch (20 ms), the memory monitor (100 ms), the system monitor
           # (500 ms) and work stealing (100 ms; one run per 1-thread worker at saturation
           # 1.0 leaves nothing to steal) cost a run 7-24 % of its time (docs/campaigns.md)
           **QUIET_LOOPS}
    with dask.config.set(cfg):
        # the scheduler's HTTP server always listens on a free loopback port (given no
        # address it would take 8787); the dashboard pages are on it when asked for
        cluster = distributed.LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": dashboard},
            silence_logs=logging.CRITICAL)
        try:
            client = distributed.Client(cluster)
        except BaseException:
            cluster.close()
            raise
    return cluster, client


def worker_version() -> str:
    """Run on each worker: the wmr-hil it imports (a worker without it cannot run a
    variant). It imports what a run needs, too, so that this one-off cost of each worker
    falls in the cluster's start, not in its first run."""
    from wmr_hil import __version__
    import wmr_hil.campaign.task  # noqa: F401
    import wmr_hil.run.runner  # noqa: F401
    import wmr_hil.campaign.variants  # noqa: F401

    return __version__


def _check_workers(client: Any, stream: TextIO) -> None:
    """Every worker can import this package (else every row would be an import error),
    at this package's version (else a warning: rows may differ)."""
    from wmr_hil import __version__

    try:
        found = client.run(worker_version, on_error="return")
    except Exception as exc:  # noqa: BLE001 - a cluster that cannot even run this
        raise CampaignError(f"--scheduler: the cluster's workers cannot run wmr-hil: {exc}") from exc
    bad = {w: v for w, v in found.items() if isinstance(v, BaseException)}
    if bad:
        raise CampaignError("workers without a usable wmr-hil (install it where each worker runs): "
                            + "; ".join(f"{w}: {type(e).__name__}: {e}" for w, e in bad.items()))
    other = {w: v for w, v in found.items() if v != __version__}
    if other:
        print(f"warning: workers run another wmr-hil than this {__version__}: "
              + ", ".join(f"{w} {v}" for w, v in other.items()), file=stream)


def run_campaign(campaign: Any, out: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False, fmt: str | None = None,
                 progress: bool = True, dashboard: bool = True,
                 stream: TextIO | None = None, only: list[dict[str, Any]] | None = None) -> Outcome:
    """Run every variant of ``campaign`` (or of ``only``, a subset) that has no row in
    ``out`` yet."""
    stream = stream if stream is not None else sys.stderr
    store = ResultStore(out, campaign, fmt, resume)
    t0 = time.monotonic()
    outcome = Outcome(Path(out), len(campaign.variants))
    with StopSignals() as stop:
        try:
            outcome = _run(campaign, store, outcome, resume, workers, scheduler, progress,
                           dashboard, stream, stop, only)
        finally:
            outcome.elapsed_s = time.monotonic() - t0
            store.close(counts=outcome.counts, interrupted=outcome.interrupted,
                        stalled=outcome.stalled, missing=outcome.missing, skipped=outcome.skipped,
                        tasks=outcome.tasks)
    return outcome


def _run(campaign: Any, store: ResultStore, outcome: Outcome, resume: bool, workers: int | None,
         scheduler: str | None, progress: bool, dashboard: bool, stream: TextIO,
         stop: StopSignals, only: list[dict[str, Any]] | None = None) -> Outcome:
    done = store.done_ids() if resume else set()
    pending = [v for v in campaign.variants if v["run_id"] not in done]
    outcome.skipped = len(campaign.variants) - len(pending)
    if only is not None:
        chosen = {v["run_id"] for v in only}
        outcome.left = sum(v["run_id"] not in chosen for v in pending)
        pending = [v for v in pending if v["run_id"] in chosen]
    print(f"campaign {campaign.name}: {len(campaign.variants)} runs"
          + (f", {outcome.skipped} already done" if resume else "")
          + f", {len(pending)} to run"
          + (f" ({outcome.left} more left for later: --limit/--only)" if outcome.left else "")
          + f" -> {store.out}", file=stream)
    if not pending:
        return outcome
    return _execute(campaign, store, pending, outcome, workers, scheduler, progress,
                    dashboard, stream, stop)


def _execute(campaign: Any, store: ResultStore, pending: list[dict[str, Any]], outcome: Outcome,
             workers: int | None, scheduler: str | None, progress: bool, dashboard: bool,
             stream: TextIO, stop: StopSignals) -> Outcome:
    dask, _ = _import_dask()
    # the embedded cluster (SpecCluster) closes for good a nanny whose worker has not come
    # back within distributed.deploy.lost-worker-timeout (15 s): on a loaded machine a
    # nanny restarting a crashed worker takes longer, and the cluster was left without
    # workers (issue 22's 30-minute hang). It is read while the cluster runs, so it is set
    # for the whole campaign: beyond it, the idle bound is what ends a campaign
    lost = f"{campaign.spec.campaign.idle_timeout_s + 60:g}s"
    with dask.config.set({"distributed.deploy.lost-worker-timeout": lost}):
        return _execute_on(campaign, store, pending, outcome, workers, scheduler, progress, dashboard,
                           stream, stop)


def _execute_on(campaign: Any, store: ResultStore, pending: list[dict[str, Any]], outcome: Outcome,
                workers: int | None, scheduler: str | None, progress: bool, dashboard: bool,
                stream: TextIO, stop: StopSignals) -> Outcome:
    c = campaign.spec.campaign
    t0 = time.monotonic()
    cluster, client = _start_cluster(campaign, workers, scheduler, dashboard, len(pending))
    bar = None
    disp = None
    try:
        if cluster is not None:  # every worker of the embedded cluster, joined, before counting
            expected = len(cluster.workers)
            try:
                client.wait_for_workers(expected, timeout=c.worker_start_timeout_s)
            except TimeoutError:
                print(f"warning: {len(client.scheduler_info()['workers'])} of {expected} workers joined "
                      f"within {c.worker_start_timeout_s:g} s; going on with those", file=stream)
        info = client.scheduler_info(n_workers=-1)
        joined = set(info.get("workers", {}))
        outcome.workers = len(joined)
        outcome.dashboard = _dashboard(client) if dashboard or scheduler else None
        where = f"the cluster at {client.scheduler.address}" if scheduler else "an embedded cluster"
        print(f"running on {where}: {outcome.workers} worker(s) joined"
              + (f"; dashboard: {outcome.dashboard}" if outcome.dashboard else ""), file=stream)
        if outcome.workers == 0:
            print(f"warning: the cluster has no worker yet; the runs wait for one (at most "
                  f"{c.idle_timeout_s:g} s: campaign.idle_timeout_s)", file=stream)
        else:
            _check_workers(client, stream)
        try:
            store.record_versions(client.get_versions(check=False))
        except Exception as exc:  # noqa: BLE001 - versions are a record, not a requirement
            store.record_versions({"error": str(exc)})
        store.note(scheduler=client.scheduler.address, workers=outcome.workers, dashboard=outcome.dashboard)
        client.register_plugin(CampaignWorkerPlugin(ignore_sigint=scheduler is None), name=PLUGIN_NAME)
        if stop.reason is not None:  # stopped while the cluster started
            outcome.interrupted = True
            outcome.missing = len(pending)
            return outcome
        t_run = time.monotonic()
        # the cluster's start: workers joined, checked, their imports done (once per campaign)
        outcome.cluster_start_s = t_run - t0
        bar = Progress(len(pending), stream=stream, enabled=progress)

        def on_row(row: dict[str, Any]) -> None:
            store.append(row)
            outcome.counts[row["status"]] = outcome.counts.get(row["status"], 0) + 1
            bar.update(row["status"])

        disp = Dispatcher(client, campaign.name, pending, batch_target_s=c.batch_target_s,
                          idle_timeout_s=c.idle_timeout_s, on_row=on_row, stream=stream, workers=joined,
                          hard_grace_s=c.run_timeout_grace_s)
        while not disp.done and disp.stalled is None:
            if stop.reason is not None:
                outcome.interrupted = True
                print(f"\n{stop.reason}: cancelling the runs not finished; the finished ones' "
                      "rows are kept", file=stream, flush=True)
                break
            disp.step()
        if disp.stalled is not None:
            outcome.stalled = disp.stalled
            print(f"\nerror: {disp.stalled}: ending the campaign; the finished runs' rows are kept",
                  file=stream, flush=True)
        outcome.running_s = time.monotonic() - t_run
        outcome.missing = len(disp.missing())
        outcome.tasks, outcome.split = disp.tasks, disp.split
    finally:
        # a second Ctrl-C only sets the flag again: it does not cut the clean-up short
        if bar is not None:
            bar.close(outcome)
        store.flush()
        if disp is not None and disp.in_flight:
            try:
                client.cancel([f for f, _ in disp.in_flight.values()], force=True)
            except Exception:  # noqa: BLE001 - the cluster may be gone already
                pass
        try:
            client.close(timeout=10)
        finally:
            if cluster is not None:
                cluster.close(timeout=20)
    return outcome
