"""No campaign waits forever (issue 22), on real dask clusters on 127.0.0.1:

- every worker dies (two ``dask worker --no-nanny`` processes killed by PID while the
  campaign runs): before, the runs left waited for a worker without end; now the campaign
  ends after ``idle_timeout_s`` with the message, exit 1, the finished rows kept, and
  ``--resume`` on fresh workers completes it;
- a plant that hangs inside its own code (where the loop cannot stop it): the task is
  cancelled past its wall-time limit, its worker restarted, the row says ``timeout``,
  and the campaign completes.
Every wait here is bounded (``proc.wait(timeout=...)``, pytest-timeout).
"""

import json
import os
import re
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

pytestmark = pytest.mark.slow

BASE = CONFIGS / "campaigns" / "scenarios" / "smoke_base.toml"
BIN = Path(sys.executable).parent
START_TIMEOUT_S = 90
IDLE_S = 4.0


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


def start_workers(address, n, d, tag, procs, logs):
    from distributed import Client

    with Client(address, timeout="30s") as c:
        before = len(c.scheduler_info(n_workers=-1)["workers"])
    new = []
    for i in range(n):
        log = open(d / f"worker-{tag}{i}.log", "w")
        logs.append(log)
        p = subprocess.Popen([str(BIN / "dask"), "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                              "--no-nanny", "--dashboard-address", "127.0.0.1:0", "--name", f"{tag}{i}"],
                             stdout=log, stderr=subprocess.STDOUT, cwd=d)
        procs.append(p)
        new.append(p)
    with Client(address, timeout="30s") as c:
        c.wait_for_workers(before + n, timeout=START_TIMEOUT_S)
    return new


@pytest.fixture
def scheduler(tmp_path):
    """A `dask scheduler` on 127.0.0.1 (stopped by PID), and the processes started beside it."""
    sfile = tmp_path / "scheduler.json"
    procs, logs = [], []
    log = open(tmp_path / "scheduler.log", "w")
    logs.append(log)
    procs.append(subprocess.Popen(
        [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address",
         "127.0.0.1:0", "--scheduler-file", str(sfile), "--idle-timeout", "600"],
        stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path))
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not sfile.exists() or not sfile.read_text().strip():
            assert procs[0].poll() is None, (tmp_path / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "dask scheduler did not start"
            time.sleep(0.2)
        address = json.loads(sfile.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        yield address, procs, logs
    finally:
        stop(procs[::-1])
        for f in logs:
            f.close()


def test_every_worker_dies_the_campaign_ends_in_bounded_time_and_resume_completes(tmp_path, scheduler):
    address, procs, logs = scheduler
    n = 16
    camp = tmp_path / "dies.toml"
    camp.write_text(textwrap.dedent(f"""
        [campaign]
        name = "dies"
        scenarios = ["{BASE}"]
        controllers = ["pid"]
        idle_timeout_s = {IDLE_S}
        [grid]
        seed = {list(range(1, n + 1))}
        """))
    workers = start_workers(address, 2, tmp_path, "a", procs, logs)
    out = tmp_path / "out"
    first = tmp_path / "first.log"
    with open(first, "w") as log:
        proc = subprocess.Popen([str(BIN / "wmr-hil"), "campaign", str(camp), "--scheduler", address,
                                 "--out", str(out)], stdout=log, stderr=subprocess.STDOUT)
        procs.append(proc)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not re.search(r"^\s+[1-9]\d*/\d+ runs", first.read_text(), re.M):
            assert proc.poll() is None, first.read_text()
            assert time.monotonic() < deadline, "no finished run within the time limit"
            time.sleep(0.02)
        for w in workers:  # every worker dies (no nanny brings it back)
            os.kill(w.pid, signal.SIGKILL)
        t_killed = time.monotonic()
        code = proc.wait(timeout=IDLE_S + 120)  # was: no end (the runs waited for a worker)
    waited = time.monotonic() - t_killed
    text = first.read_text()
    assert code == 1, text
    assert f"error: no worker connected for {IDLE_S:.0f} s" in text, text
    assert "--resume" in text and "worker left" in text
    kept = read_rows(out)
    assert 0 < len(kept) < n and all(r["status"] == "ok" for r in kept)
    s0 = read_manifest(out)["sessions"][0]
    assert s0["stalled"].startswith("no worker connected") and s0["missing"] == n - len(kept)
    assert waited >= IDLE_S  # it waited for a worker as configured, then ended
    start_workers(address, 2, tmp_path, "b", procs, logs)
    code, _, err = run_cli("campaign", str(camp), "--scheduler", address, "--out", str(out), "--resume")
    assert code == 0, err
    assert f"{n} runs, {len(kept)} already done, {n - len(kept)} to run" in err
    rows = read_rows(out)
    assert len(rows) == n and all(r["status"] == "ok" for r in rows)
    assert {r["run_id"]: r["finished_at"] for r in rows if r["run_id"] in {k["run_id"] for k in kept}} == \
        {r["run_id"]: r["finished_at"] for r in kept}


def test_a_plant_that_hangs_is_a_timeout_row_and_its_worker_is_restarted(tmp_path, monkeypatch):
    plugin_dir = campaign_plants.install(tmp_path / "plants")
    monkeypatch.syspath_prepend(str(plugin_dir))  # the workers are spawned with this path
    camp = tmp_path / "hang.toml"
    camp.write_text(textwrap.dedent(f"""
        [campaign]
        name = "hang"
        scenarios = ["{BASE}"]
        controllers = ["pid"]
        plants = ["reference", "test_hang"]
        run_timeout_factor = 1.0
        run_timeout_margin_s = 2.0
        run_timeout_grace_s = 3.0
        [set]
        duration_s = 2.0
        [grid]
        seed = [1, 2]
        """))
    out = tmp_path / "out"
    code, text, err = run_cli("campaign", str(camp), "--workers", "2", "--out", str(out), "--no-dashboard")
    assert code == 0, err
    rows = {(r["plant"], r["seed"]): r for r in read_rows(out)}
    assert len(rows) == 4, err
    for seed in (1, 2):
        assert rows["reference", seed]["status"] == "ok"
        hung = rows["test_hang", seed]
        assert hung["status"] == "timeout" and "did not stop itself" in hung["error"], hung
        assert "took more than 4 s" in hung["error"]  # 1.0 x 2.0 s + 2.0 s
    assert err.count("restarting that worker") == 2
    assert "2 ok, 0 stopped, 0 raised, 0 crashed, 2 timed out" in text
