"""SIGTERM and SIGINT stop a real ``wmr-hil`` process safely, in lockstep and on the wall
clock, on every link: zero torque is the recording's last row, the recording is closed
with the reason, the JSON holds what was done, the exit code is 1, and no node outlives
the run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

LINKS = ("reference", "fmu", "can", "zenoh")
TORQUES = ("tau_left_nm", "tau_right_nm", "tau_left_applied_nm", "tau_right_applied_nm")


def children(pid: int) -> list[int]:
    out: list[int] = []
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out += [int(x) for x in f.read().split()]
    except (FileNotFoundError, ProcessLookupError):
        pass
    return out


def alive(pid: int) -> bool:
    """Running (a zombie waiting for a reaper counts as dead)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):  # gone before the open, or while reading
        return False


def rows(csv: Path) -> int:
    try:
        return max(0, csv.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


def start(args: list[str], tmp: Path) -> tuple[subprocess.Popen, Path]:
    rec = tmp / "rec"
    p = subprocess.Popen([sys.executable, "-m", "wmr_hil.cli", *args, "--record", str(rec),
                          "--json", str(tmp / "out.json")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return p, rec


def wait_rows(p: subprocess.Popen, csv: Path, n: int, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while rows(csv) < n:
        if p.poll() is not None:
            pytest.fail(f"the run ended before it was signalled: {p.communicate()}")
        if time.monotonic() > deadline:
            p.kill()
            pytest.fail(f"no {n} rows in {csv} within {timeout_s} s")
        time.sleep(0.02)


def read_csv(csv: Path) -> tuple[list[str], list[list[float]]]:
    lines = csv.read_text().splitlines()
    head = lines[0].split(",")
    return head, [[float(v) for v in ln.split(",")] for ln in lines[1:]]


def check_stopped(p: subprocess.Popen, tmp: Path, csv: Path, sig: signal.Signals,
                  nodes: list[int]) -> dict:
    out, err = p.communicate(timeout=60)
    assert p.returncode == 1, (p.returncode, err[-2000:])
    assert f"stopped by {sig.name}" in err and "Traceback" not in err, err[-2000:]
    doc = json.loads((tmp / "out.json").read_text())
    meta = json.loads(csv.with_name(csv.name[:-4] + ".meta.json").read_text())
    assert meta["status"] == "stopped" and sig.name in meta["result"]["stop_reason"]
    assert sig.name in meta["last_row"] and meta["rows"] == meta["result"]["ticks"] + 1
    head, data = read_csv(csv)
    assert len(data) == meta["rows"], "every row on disk, the file closed whole"
    last, before = data[-1], data[-2]
    for c in TORQUES:
        assert last[head.index(c)] == 0.0, (c, last)
    assert any(before[head.index(c)] != 0.0 for c in TORQUES)  # the run was driving
    assert last[0] >= before[0]
    deadline = time.monotonic() + 10
    while any(alive(n) for n in nodes) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(n) for n in nodes), f"node process(es) {nodes} outlived the run"
    return doc


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("mode", ["lockstep", "wall"])
@pytest.mark.parametrize("link", LINKS)
@pytest.mark.fmu
def test_signal_is_a_safe_stop_on_every_link(tmp_path, link, mode, sig):
    # 30 s either way: in lockstep a fast machine would otherwise finish case 2 before the signal
    args = ["run", "case2", "--plant", link, "--controller", "ftc", "--duration", "30"]
    if mode == "wall":
        args += ["--realtime"]
    p, rec = start(args, tmp_path)
    csv = rec / f"case2_ftc_{link}.csv"
    wait_rows(p, csv, 300)
    nodes = children(p.pid)
    p.send_signal(sig)
    doc = check_stopped(p, tmp_path, csv, sig, nodes)
    assert doc["completed"] is False and doc["ticks"] >= 300
    assert sig.name in doc["stop_reason"]
    if mode == "wall":
        assert doc["timing"]["ticks"] == doc["ticks"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_stops_compare_and_keeps_what_was_done(tmp_path, sig):
    """The first controller's run completes; the signal lands in the second: that run
    stops safely, the third never starts, the JSON has both, the exit code is 1."""
    p, rec = start(["compare", "case1", "--plant", "reference", "--controllers-list",
                    "pid,ipid,ftc"], tmp_path)
    second = rec / "case1_ipid_reference.csv"
    wait_rows(p, second, 300)
    p.send_signal(sig)
    doc = check_stopped(p, tmp_path, second, sig, [])
    assert doc["stopped"] == f"stopped by {sig.name}"
    assert list(doc["controllers"]) == ["pid", "ipid"]
    assert doc["controllers"]["pid"]["completed"] is True
    assert doc["controllers"]["ipid"]["completed"] is False
    assert not (rec / "case1_ftc_reference.csv").exists()


@pytest.mark.fmu
def test_signal_during_set_up_stops_at_once(tmp_path):
    """SIGTERM while the zenoh node is being started: no run, the node gone, exit 1."""
    p = subprocess.Popen([sys.executable, "-m", "wmr_hil.cli", "run", "case2", "--plant",
                          "zenoh", "--json", str(tmp_path / "out.json")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not children(p.pid) and time.monotonic() < deadline:
        time.sleep(0.01)
    nodes = children(p.pid)
    assert nodes, "the zenoh node was never started"
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 1 and "stopped by SIGTERM" in err and "Traceback" not in err, err
    doc = json.loads((tmp_path / "out.json").read_text())
    assert doc["completed"] is False
    deadline = time.monotonic() + 10
    while any(alive(n) for n in nodes) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(n) for n in nodes)
