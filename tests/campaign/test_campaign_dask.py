"""Campaigns on real dask clusters: the embedded LocalCluster with 1 and 2 workers, and a
`dask scheduler` with two `dask worker` processes started (and stopped) here on 127.0.0.1.

Shown: smoke.toml gives the same rows (apart from timing and worker columns) everywhere
and as a plain loop in this process; a run that raises and a worker that really dies
(SIGSEGV) become marked rows and the campaign finishes; Ctrl-C (SIGINT to a real
`wmr-hil campaign` process group) keeps the finished rows and `--resume` runs only the
missing ones. Every socket the clusters listen on is on 127.0.0.1.
"""

import json
import re
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import campaign_plants
from conftest import CONFIGS, run_cli
from wmr_hil.campaign.store import read_manifest, read_rows
from wmr_hil.campaign.task import TIMING_COLUMNS, LinkPool, run_variant
from wmr_hil.campaign.variants import load_campaign

pytestmark = pytest.mark.slow

SMOKE = CONFIGS / "campaigns" / "smoke.toml"
BASE = CONFIGS / "campaigns" / "scenarios" / "smoke_base.toml"
BIN = Path(sys.executable).parent
START_TIMEOUT_S = 90
N_SEEDS = 30  # x2 controllers: enough runs that Ctrl-C after the first finished one lands mid-campaign


def comparable(rows):
    return sorted(({k: v for k, v in r.items() if k not in TIMING_COLUMNS} for r in rows),
                  key=lambda r: r["run_id"])


def listening_addresses(pids):
    import psutil

    out = set()
    for pid in pids:
        try:
            procs = [psutil.Process(pid)] + psutil.Process(pid).children(recursive=True)
        except psutil.NoSuchProcess:
            continue
        for p in procs:
            try:
                out |= {c.laddr.ip for c in p.net_connections(kind="inet") if c.status == "LISTEN"}
            except psutil.NoSuchProcess:
                pass
    return out


def stop(procs):
    """Stop processes we started, by PID: SIGTERM, a bounded wait, then SIGKILL."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + 15
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


@pytest.fixture(scope="module")
def plugin_dir(tmp_path_factory):
    return campaign_plants.install(tmp_path_factory.mktemp("plants"))


@pytest.fixture(scope="module")
def external_cluster(tmp_path_factory, plugin_dir):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1, stopped by PID."""
    d = tmp_path_factory.mktemp("cluster")
    sfile = d / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin_dir), os.environ.get("PYTHONPATH", "")]),
           "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1",
           "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "1.0"}
    procs = []
    logs = []
    try:
        log = open(d / "scheduler.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sfile),
             "--idle-timeout", "600"], env=env, stdout=log, stderr=subprocess.STDOUT, cwd=d))
        deadline = time.monotonic() + START_TIMEOUT_S
        while not sfile.exists() or not sfile.read_text().strip():
            assert procs[0].poll() is None, (d / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "dask scheduler did not start"
            time.sleep(0.2)
        address = json.loads(sfile.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            log = open(d / f"worker{i}.log", "w")
            logs.append(log)
            procs.append(subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                 "--dashboard-address", "127.0.0.1:0", "--death-timeout", "60",
                 "--name", f"w{i}"], env=env, stdout=log, stderr=subprocess.STDOUT, cwd=d))
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield address, [p.pid for p in procs]
    finally:
        stop(procs)
        for log in logs:
            log.close()


@pytest.fixture(scope="module")
def smoke_sequential():
    c = load_campaign(SMOKE)
    pool = LinkPool()
    return comparable(run_variant(v, pool) for v in c.variants)


@pytest.mark.parametrize("where", ["workers=1", "workers=2", "external"])
def test_smoke_gives_the_same_rows_everywhere(tmp_path, where, smoke_sequential, external_cluster):
    out = tmp_path / "out"
    if where == "external":
        address, pids = external_cluster
        args = ["--scheduler", address]
    else:
        args = ["--workers", where.split("=")[1], "--no-dashboard"]
    code, text, err = run_cli("campaign", str(SMOKE), "--out", str(out), *args)
    assert code == 0, err
    rows = read_rows(out)
    assert len(rows) == 20 and all(r["status"] == "ok" for r in rows)
    assert comparable(rows) == smoke_sequential
    assert len({r["worker"] for r in rows}) == (1 if where == "workers=1" else 2)
    m = read_manifest(out)
    assert m["sessions"][0]["workers"] == (1 if where == "workers=1" else 2)
    if where == "external":
        assert m["sessions"][0]["scheduler"] == address and "dashboard: http://127.0.0.1:" in err
        versions = json.loads((out / "versions.json").read_text())
        assert len(versions["cluster"]["workers"]) == 2
        assert listening_addresses(pids) == {"127.0.0.1"}


def test_a_raising_run_and_a_crashing_worker_are_marked_rows(tmp_path, plugin_dir, monkeypatch):
    monkeypatch.syspath_prepend(str(plugin_dir))  # the workers are spawned with this path
    camp = tmp_path / "failures.toml"
    camp.write_text(textwrap.dedent(f"""
        [campaign]
        name = "failures"
        scenarios = ["{BASE}"]
        controllers = ["ftc"]
        plants = ["reference", "test_raise", "test_segfault"]
        format = "csv"
        allowed_failures = 1
        [set]
        duration_s = 1.0
        "evaluation.start_s" = 0.2
        "faults[0].start_s, faults[1].start_s, faults[2].start_s" = 0.5
        [grid]
        seed = [1, 2]
        """))
    out = tmp_path / "out"
    code, text, err = run_cli("campaign", str(camp), "--workers", "2", "--out", str(out))
    assert code == 0, err
    rows = {(r["plant"], r["seed"]): r for r in read_rows(out)}
    assert len(rows) == 6, (text, err, (out / "runs.csv").read_text())
    for seed in (1, 2):
        assert rows["reference", seed]["status"] == "ok"
        bad = rows["test_raise", seed]
        assert bad["status"] == "error" and "RuntimeError: test plant raised" in bad["error"]
        crash = rows["test_segfault", seed]
        assert crash["status"] == "crashed" and crash["ticks"] is None
        assert "KilledWorker: its worker process died 2 times" in crash["error"]
    assert "2 ok, 0 stopped, 2 raised, 2 crashed" in text


def test_ctrl_c_keeps_finished_rows_and_resume_runs_only_the_missing(tmp_path):
    camp = tmp_path / "long.toml"
    camp.write_text(textwrap.dedent(f"""
        [campaign]
        name = "long"
        scenarios = ["{BASE}"]
        controllers = ["pid", "ftc"]
        [set]
        duration_s = 4.0
        [grid]
        seed = {list(range(1, N_SEEDS + 1))}
        """))
    total = 2 * N_SEEDS
    out = tmp_path / "out"
    log = open(tmp_path / "first.log", "w")
    proc = subprocess.Popen([str(BIN / "wmr-hil"), "campaign", str(camp), "--workers", "2",
                             "--out", str(out), "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)  # its own process group, as a terminal's job
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        # the first progress line says a run has finished (rows reach a part file only every
        # 2 s, which on a fast machine can be after the last run: interrupt on the log instead)
        while not re.search(r"^\s+[1-9]\d*/\d+ runs", (tmp_path / "first.log").read_text(), re.M):
            assert proc.poll() is None, (tmp_path / "first.log").read_text()
            assert time.monotonic() < deadline, "no finished run within the time limit"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C does: the whole foreground group
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        log.close()
    first = (tmp_path / "first.log").read_text()
    assert code == 1, first
    assert "campaign stopped (interrupted)" in first and "--resume" in first
    kept = read_rows(out)
    assert 0 < len(kept) < total and all(r["status"] == "ok" for r in kept)
    m = read_manifest(out)
    assert m["sessions"][0]["interrupted"] is True and sum(m["sessions"][0]["counts"].values()) == len(kept)
    code, text, err = run_cli("campaign", str(camp), "--out", str(out), "--resume", "--workers", "2",
                              "--no-dashboard")
    assert code == 0, err
    assert f"{total} runs, {len(kept)} already done, {total - len(kept)} to run" in err
    rows = read_rows(out)
    assert len(rows) == total and len({r["run_id"] for r in rows}) == total
    assert {r["run_id"]: r["finished_at"] for r in rows if r["run_id"] in {k["run_id"] for k in kept}} == \
        {r["run_id"]: r["finished_at"] for r in kept}  # the first session's rows, untouched
    m = read_manifest(out)
    assert sum(m["sessions"][1]["counts"].values()) == total - len(kept)
    code, text, err = run_cli("campaign", str(camp), "--out", str(out), "--resume")
    assert code == 0 and "0 to run" in err


def _profiler_enabled() -> bool:
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled"))


def _loop_intervals() -> dict:
    import dask

    from wmr_hil.campaign.execute import QUIET_LOOPS

    return {k: dask.config.get(k) for k in QUIET_LOOPS}


def _stealing(dask_scheduler) -> bool:
    return "stealing" in dask_scheduler.extensions


@pytest.mark.parametrize("dashboard", [False, True])
def test_embedded_workers_profile_only_for_the_dashboard(dashboard):
    """The workers' statistical profiler (a thread taking the GIL every 10 ms) feeds only
    the dashboard: off in an embedded cluster without it, on (dask's default) with it."""
    from wmr_hil.campaign.execute import _start_cluster

    c = load_campaign(SMOKE)
    cluster, client = _start_cluster(c, 1, None, dashboard, 1)
    try:
        found = client.run(_profiler_enabled)
        assert list(found.values()) == [dashboard], found
        # the event loops' wake-ups beside the run: seldom, and no work stealing
        from wmr_hil.campaign.execute import QUIET_LOOPS
        assert list(client.run(_loop_intervals).values()) == [QUIET_LOOPS]
        assert QUIET_LOOPS["distributed.admin.tick.interval"] == "1s"
        assert client.run_on_scheduler(_stealing) is False
    finally:
        client.close()
        cluster.close()
