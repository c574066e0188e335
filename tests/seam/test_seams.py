"""The core (``wmr_hil/``) reaches transports only through named registries, never by
importing ``bridges`` itself; a telemetry transport is pluggable like a link."""

from __future__ import annotations

import ast
import sys

import pytest

from conftest import ROOT
from wmr_hil.exceptions import LinkInitializationError
from wmr_hil.run import telemetry as tm
from wmr_hil.seam.registry import TELEMETRY


def _static_imports(path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            out.append("." * node.level + (node.module or ""))
        elif isinstance(node, ast.Import):
            out.extend(a.name for a in node.names)
    return out


def test_the_core_never_imports_a_bridge_module():
    offenders = []
    for path in sorted((ROOT / "wmr_hil").rglob("*.py")):
        for mod in _static_imports(path):
            if mod.lstrip(".").split(".")[0] == "bridges" or mod.startswith("wmr_hil.bridges"):
                offenders.append(f"{path.relative_to(ROOT)}: {mod}")
    assert not offenders, offenders


def test_unknown_telemetry_transport_names_the_field_and_the_known_ones():
    with pytest.raises(LinkInitializationError) as ei:
        tm.telemetry_class("carrier_pigeon")
    msg = str(ei.value)
    assert "telemetry" in msg and "'carrier_pigeon'" in msg and "zenoh" in msg


def test_zenoh_telemetry_resolves_to_the_bridge_class():
    pytest.importorskip("zenoh")
    from wmr_hil.bridges.zenoh import ZenohTelemetryPublisher
    assert tm.telemetry_class("zenoh") is ZenohTelemetryPublisher


class MemoryTelemetry:
    """A telemetry transport that keeps what it is sent (the seam's contract, no bus)."""

    instances: list["MemoryTelemetry"] = []

    def __init__(self, session_config, robot_id, every_n_ticks, *, listen=None, connect=None):
        self.every_n_ticks = every_n_ticks
        self.key = f"memory/{robot_id}"
        self.endpoint = None
        self.session = object()
        self.sent: list[dict] = []
        self.closed = False
        MemoryTelemetry.instances.append(self)

    @property
    def published(self) -> int:
        return len(self.sent)

    def publish(self, t, pose, errors=None, fault_estimates=None, timing=None) -> bool:
        return self.send(len(self.sent), t, pose, errors, fault_estimates, timing)

    def send(self, tick, t, pose, errors=None, fault_estimates=None, timing=None, **extra) -> bool:
        self.sent.append({"tick": tick, "t_s": t, "pose": pose, **extra})
        return True

    def close(self) -> None:
        self.closed = True
        self.session = None


def test_a_registered_transport_carries_a_runs_telemetry(monkeypatch, case1):
    monkeypatch.setitem(TELEMETRY.builtins, "memory", f"{__name__}:MemoryTelemetry")
    assert sys.modules[__name__].MemoryTelemetry is MemoryTelemetry
    from wmr_hil.run.runner import run_scenario
    tel = tm.TelemetryPublisher(robot_id="r9", every_n_ticks=50, transport="memory")
    assert tel.key == "memory/r9" and tel.endpoint is None
    res = run_scenario(case1, "ftc", "reference", None, None, duration_s=0.5, telemetry=tel)
    pub = MemoryTelemetry.instances[-1]
    assert res.completed and pub.closed
    ticks = [m["tick"] for m in pub.sent if not m.get("final")]
    assert ticks == list(range(0, res.ticks, 50))
    assert pub.sent[-1]["final"] is True and pub.sent[-1]["completed"] is True
