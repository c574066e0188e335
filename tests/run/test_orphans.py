"""No orphans: every node process the project starts ends with the process that started
it, in every kill order (SIGKILL of the controller included), through the one helper
``wmr_hil.run.procs`` (spawn + die_with_parent). Real processes throughout."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from test_safe_stop import alive, children

pytestmark = pytest.mark.slow
SOCKETCAN = Path("/sys/class/net/vcan0").exists()


def wait_for(pred, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.02)


def gone_within(pids: list[int], timeout_s: float = 8.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while any(alive(p) for p in pids):
        if time.monotonic() > deadline:
            for p in pids:  # do not leave them behind for the next test
                try:
                    os.kill(p, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            return False
        time.sleep(0.02)
    return True


def rows(csv: Path) -> int:
    try:
        return csv.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


# -- the zenoh plant node, started by a run ----------------------------------------------------

def start_zenoh_run(tmp: Path, realtime: bool = False) -> tuple[subprocess.Popen, Path]:
    args = [sys.executable, "-m", "wmr_hil.cli", "run", "case2", "--plant", "zenoh",
            "--record", str(tmp)]
    if realtime:
        args += ["--realtime", "--duration", "30"]
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return p, tmp / "case2_ftc_zenoh.csv"


@pytest.mark.zenoh
@pytest.mark.fmu
@pytest.mark.parametrize("order", ["SIGKILL-controller", "SIGKILL-controller-wall", "SIGTERM-controller",
                                   "SIGINT-controller", "SIGKILL-controller-during-start-up",
                                   "SIGKILL-node", "SIGTERM-node"])
def test_zenoh_node_never_outlives_its_controller(tmp_path, order):
    p, csv = start_zenoh_run(tmp_path, realtime=order.endswith("-wall"))
    wait_for(lambda: children(p.pid) or p.poll() is not None, 60, "the node process")
    nodes = children(p.pid)
    assert nodes, p.communicate()
    if not order.endswith("during-start-up"):
        wait_for(lambda: rows(csv) > 200 or p.poll() is not None, 90, "the run under way")
        assert p.poll() is None, p.communicate()
    target, sig = order.split("-")[1], getattr(signal, order.split("-")[0])
    os.kill(p.pid if target == "controller" else nodes[0], sig)
    err = p.communicate(timeout=60)[1]
    assert gone_within(nodes), f"{order}: node {nodes} outlived the controller"
    if sig == signal.SIGKILL and target == "controller":
        assert p.returncode == -signal.SIGKILL
    else:  # the controller stops safely and says why
        assert p.returncode == 1 and "Traceback" not in err, err
        assert ("stopped by" in err) if target == "controller" else ("node" in err), err


# -- the CAN drive node module, started through the same helper ---------------------------------

PARENT = textwrap.dedent("""
    import subprocess, sys, time
    from wmr_hil.run.procs import spawn
    node = spawn([sys.executable, "-m", "wmr_hil.bridges.can", sys.argv[2], "--interface",
                  "virtual", "--channel", "orphan-test", "--plant", "reference"], "node",
                 stderr=subprocess.PIPE, text=True)
    if sys.argv[1] == "ready":
        while "serving" not in node.stderr.readline():  # "... serving 'reference' on ..."
            pass
    print(node.pid, flush=True)
    time.sleep(120)
""")


@pytest.mark.can
@pytest.mark.parametrize("sim", ["node", "cia402", "odrive"])
@pytest.mark.parametrize("order", ["SIGKILL-parent", "SIGTERM-parent", "SIGINT-parent",
                                   "SIGKILL-parent-during-start-up"])
def test_can_node_process_dies_with_its_parent(order, sim):
    """Every CAN bridge process (the wmr drive node, the simulated CiA 402 and ODrive
    drives). The parent is killed without any clean-up of its own (SIGTERM and SIGINT of a
    plain script end it at once): only the node's own die_with_parent can end the node."""
    if sim == "cia402":
        pytest.importorskip("canopen")
    phase = "start" if order.endswith("start-up") else "ready"
    parent = subprocess.Popen([sys.executable, "-c", PARENT, phase, sim], stdout=subprocess.PIPE,
                              text=True)
    node = int(parent.stdout.readline())
    assert alive(node)
    os.kill(parent.pid, getattr(signal, order.split("-")[0]))
    parent.wait(timeout=30)
    assert gone_within([node]), f"{order}: the CAN node {node} outlived its parent"


@pytest.mark.parametrize("when", ["parent-already-gone", "parent-dies-later"])
def test_die_with_parent_closes_the_race(when):
    """A node whose parent died before it could arm PR_SET_PDEATHSIG stops at once (the
    pid check); one whose parent dies later is signalled (the kernel, or the watch)."""
    code = ("import time; from wmr_hil.run.procs import die_with_parent; "
            "print(die_with_parent(), flush=True); time.sleep(60)")
    if when == "parent-already-gone":
        env = dict(os.environ, WMR_HIL_PARENT_PID="999999999")  # not our parent
        t0 = time.monotonic()
        child = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.DEVNULL)
        assert child.wait(timeout=10) == -signal.SIGTERM  # instead of sleeping 60 s
        assert time.monotonic() - t0 < 10
        return
    parent = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import subprocess, sys, time
        from wmr_hil.run.procs import spawn
        c = spawn([sys.executable, "-c", {code!r}], stdout=subprocess.PIPE, text=True)
        line = c.stdout.readline()
        print(c.pid, line.strip(), flush=True)
        time.sleep(60)
    """)], stdout=subprocess.PIPE, text=True)
    pid, armed = parent.stdout.readline().split(" ", 1)
    assert "'pdeathsig': True" in armed
    parent.kill()
    parent.wait()
    assert gone_within([int(pid)], 5.0)


# -- the CAN link's own node process, on a real bus (vcan-uml) ----------------------------------

@pytest.mark.socketcan
@pytest.mark.skipif(not SOCKETCAN, reason="no SocketCAN vcan0 here; run inside ../shared/tools/vcan-uml/run")
@pytest.mark.parametrize("profile, order", [
    ("can", "SIGKILL-controller"), ("can", "SIGTERM-controller"), ("can", "SIGKILL-node"),
    ("cia402", "SIGKILL-controller"), ("odrive", "SIGKILL-controller")])
def test_can_link_node_process_on_vcan0(tmp_path, order, profile):
    """The CAN link's own node process, for every profile (wmr node, simulated CiA 402 and
    ODrive drives), on a real bus."""
    import shutil

    from wmr_hil.resources import config_path
    shutil.copytree(config_path("can"), tmp_path / "can")  # the DBC and EDS beside it
    cfg = tmp_path / "can" / f"{profile}.toml"
    text = cfg.read_text()
    text = text.replace('interface = "virtual"', 'interface = "socketcan"')
    text = text.replace('node = "thread"', 'node = "process"').replace('plant = "fmu"', 'plant = "reference"')
    cfg.write_text(text)
    p = subprocess.Popen([sys.executable, "-m", "wmr_hil.cli", "run", "case2", "--plant", "can",
                          "--link-config", str(cfg), "--record", str(tmp_path)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    csv = tmp_path / "case2_ftc_can.csv"
    wait_for(lambda: rows(csv) > 100 or p.poll() is not None, 120, "the run under way")
    nodes = children(p.pid)
    assert p.poll() is None and nodes, p.communicate()
    target, sig = order.split("-")[1], getattr(signal, order.split("-")[0])
    os.kill(p.pid if target == "controller" else nodes[0], sig)
    err = p.communicate(timeout=60)[1]
    assert gone_within(nodes), f"{order}: node {nodes} outlived the controller"
    if not (sig == signal.SIGKILL and target == "controller"):
        assert p.returncode == 1 and "Traceback" not in err, err
