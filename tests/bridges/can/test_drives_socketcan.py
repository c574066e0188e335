"""The simulated CiA 402 drives and ODrive axes as their own process on a SocketCAN vcan0
(``wmr-hil bridge cia402|odrive``, and ``node = "process"``), and lockstep runs against them.

Only where vcan0 exists: ``../shared/tools/vcan-uml/run .venv/bin/python -m pytest -m socketcan``
(system calls there are ~150x slower: a few hundred ticks per case)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from dataclasses import asdict

import can
import pytest

from wmr_hil.bridges.can import CanLink
from wmr_hil.exceptions import LinkOperationError
from wmr_hil.run.loop import run_lockstep
from wmr_hil.control.metrics import MetricsAccumulator
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.reference import ReferencePlantLink

from drives_helpers import DT, PROFILES, link_config  # noqa: E402
from test_can_link import case2_like, controller  # noqa: E402

pytestmark = [pytest.mark.can, pytest.mark.socketcan]
BUS = {"interface": "socketcan", "channel": "vcan0"}
SLOW = {"start_timeout_s": 60.0, "response_timeout_s": 5.0}


@pytest.fixture(autouse=True)
def _need_vcan0():
    try:
        can.Bus(**BUS).shutdown()
    except Exception as exc:
        pytest.skip(f"no SocketCAN vcan0 here ({type(exc).__name__}: {exc}); "
                    f"run inside ../shared/tools/vcan-uml/run")


def _run(link, duration_s=0.3, fault_s=0.15):
    met = MetricsAccumulator(0.05, duration_s, fault_s)
    return run_lockstep(link, controller(), case2_like(fault_s), DT, duration_s, met)


def _sim_cmd(profile: str, cfg, *extra: str) -> list[str]:
    return [sys.executable, "-m", "wmr_hil.cli", "bridge", profile, "--link-config", str(cfg),
            "--interface", "socketcan", "--channel", "vcan0", "--plant", "reference",
            "--initial-json", json.dumps(asdict(InitialState())), "--duration", "300", *extra]


@pytest.mark.parametrize("profile", PROFILES)
def test_bridge_process_serves_a_lockstep_run(tmp_path, profile):
    cfg = link_config(tmp_path, profile, link={"node": "external"})
    ref = _run(ReferencePlantLink(RobotParams(), InitialState()))
    proc = subprocess.Popen(_sim_cmd(profile, cfg), stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        link = CanLink(RobotParams(), InitialState(), DT, **BUS, link_config=cfg, **SLOW)
        res = _run(link)
        st = link.stats()
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert f"{profile} simulated drives stopped" in err
    assert res.completed and res.ticks == 300
    for k, v in ref.metrics.items():
        if isinstance(v, float) and v:
            assert res.metrics[k] == pytest.approx(v, rel=2e-3 if profile == "cia402" else 1e-4), k
    assert st["bad_payload"] == st["timeouts"] == 0


@pytest.mark.parametrize("profile, misbehave, match", [
    ("cia402", "emcy@100", "EMCY 0x2310 (continuous over-current; current, device output side)"),
    ("odrive", "axis_error@100", "axis error 0x00000040 (MOTOR_FAILED)")])
def test_link_started_process_and_a_drive_that_fails_mid_run(tmp_path, profile, misbehave, match):
    cfg = link_config(tmp_path, profile, link={"node": "process", "plant": "reference"},
                      sim={"misbehave": {"left": misbehave}})
    link = CanLink(RobotParams(), InitialState(), DT, **BUS, link_config=cfg, **SLOW)
    proc = link._proc
    assert proc is not None and proc.poll() is None
    with pytest.raises(LinkOperationError, match=re.escape(match)) as ei:
        _run(link, 1.0, 0.5)
    assert 99 <= ei.value.result.ticks <= 102
    assert proc.poll() == 0  # terminated cleanly by the link's shutdown


@pytest.mark.parametrize("profile", PROFILES)
def test_a_second_sender_on_vcan0_is_a_bus_fault(tmp_path, profile):
    """The simulated drives as their own process on vcan0, and a second node (this process)
    sending a copy of the left drive's feedback with other data from its 100th frame on."""
    from test_drives_senders import FEEDBACK, Twin
    cfg = link_config(tmp_path, profile, link={"node": "process", "plant": "reference"})
    link = CanLink(RobotParams(), InitialState(), DT, **BUS, link_config=cfg, **SLOW)
    fid, name = FEEDBACK[profile]
    tw = Twin(BUS, fid, conflicting=True, after=100, same_slot=False)
    try:
        with pytest.raises(LinkOperationError) as ei:
            _run(link, 1.0, 0.5)
    finally:
        tw.close()
    msg = str(ei.value)
    assert f"can: bus fault: two senders of {name} (id 0x{fid:03X}) on socketcan 'vcan0'" in msg
    assert "other data than the last" in msg
    assert not ei.value.result.completed and ei.value.result.ticks < 1000
