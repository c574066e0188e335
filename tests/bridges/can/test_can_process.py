"""The drive node as its own process on a SocketCAN bus (vcan0), and lockstep runs against it.

Only where vcan0 exists: ``../shared/tools/vcan-uml/run .venv/bin/python -m pytest -m socketcan``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import asdict

import can
import pytest

from wmr_hil.bridges.can import CanLink
from wmr_hil.control.metrics import MetricsAccumulator
from wmr_hil.run.loop import run_lockstep
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlantLink

from test_can_link import DT, REL_TRACKING, case2_like, controller  # noqa: E402  (same folder)

pytestmark = [pytest.mark.can, pytest.mark.socketcan]

BUS = {"interface": "socketcan", "channel": "vcan0"}


@pytest.fixture(autouse=True)
def _need_vcan0():
    try:
        can.Bus(**BUS).shutdown()
    except Exception as exc:
        pytest.skip(f"no SocketCAN vcan0 here ({type(exc).__name__}: {exc}); "
                    f"run inside ../shared/tools/vcan-uml/run")


def _run(link, duration_s=2.0, fault_s=1.0):
    met = MetricsAccumulator(0.5, duration_s, fault_s)
    return run_lockstep(link, controller(), case2_like(fault_s), DT, duration_s, met)


def _node_cmd(*extra: str) -> list[str]:
    return [sys.executable, "-m", "wmr_hil.cli", "bridge", "can", "--interface", "socketcan",
            "--channel", "vcan0", "--plant", "reference",
            "--initial-json", json.dumps(asdict(InitialState())), "--duration", "300", *extra]


def test_cli_bridge_node_serves_a_lockstep_run():
    ref = _run(ReferencePlantLink(RobotParams(), InitialState()))
    proc = subprocess.Popen(_node_cmd(), stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        link = CanLink(RobotParams(), InitialState(), DT, **BUS, node="external",
                       start_timeout_s=60.0, response_timeout_s=5.0)
        res = _run(link)
        st = link.stats()
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "can drive node stopped" in err
    assert res.completed
    for k, v in ref.metrics.items():
        assert res.metrics[k] == pytest.approx(v, rel=REL_TRACKING, abs=1e-12), k
    assert st["lost"] == st["bad_payload"] == st["timeouts"] == 0


def test_link_starts_and_stops_its_node_process():
    link = CanLink(RobotParams(), InitialState(), DT, **BUS, node="process", plant="reference",
                   start_timeout_s=60.0, response_timeout_s=5.0)
    proc = link._proc
    assert proc is not None and proc.poll() is None
    res = _run(link, 1.0, 0.5)
    assert res.completed and res.ticks == 1000
    assert proc.poll() == 0  # terminated cleanly by shutdown
