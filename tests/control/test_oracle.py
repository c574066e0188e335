"""The oracle: the only controller that reads the truth, through the runner's handle; no
other controller can reach it."""

import collections
import gc
import re
import types
from pathlib import Path

import pytest

from conftest import SCENARIOS
from wmr_hil.config.scenario import load_scenario
from wmr_hil.control.controllers import Controller
from wmr_hil.seam.faults import FaultLayer
from wmr_hil.sensing.fused import FusedController
from wmr_hil.seam.link import Link
from wmr_hil.control.oracle import TruthHandle
from wmr_hil.seam.reference import ReferencePlant, ReferencePlantLink
from wmr_hil.run.sensing import build_controller, sensor_model
from wmr_hil.sensing.sensors import SensorModel

TRUTH_TYPES = (TruthHandle, FaultLayer, Link, SensorModel, ReferencePlant)


def _reachable(root):
    """Every object reachable from ``root`` through its state: attributes, slots and
    containers, not through types, modules or functions (whose globals are the program)."""
    seen, out = set(), []
    todo = collections.deque([root])
    skip = (type, types.ModuleType, types.FunctionType, types.BuiltinFunctionType,
            types.MethodType, types.CodeType)
    while todo:
        o = todo.popleft()
        if id(o) in seen or isinstance(o, skip):
            continue
        seen.add(id(o))
        out.append(o)
        todo.extend(gc.get_referents(o))
        for name in getattr(type(o), "__slots__", ()):  # slots of plain-float holders
            v = getattr(o, name, None)
            if v is not None:
                todo.append(v)
    return out


def _built(sc, name):
    spec = sc.controller(name)
    link = ReferencePlantLink(sc.robot, sc.initial, sc.rk4_step_s)
    layer = FaultLayer(link, sc.faults, sc.dt_s, spec.model, sensors=sensor_model(sc, spec))
    return build_controller(sc, spec, layer), layer


@pytest.mark.parametrize("scenario", ["case2", "case2_lidar"])
def test_no_controller_but_the_oracle_reaches_the_truth(scenario):
    sc = load_scenario(SCENARIOS / f"{scenario}.toml")
    names = [n for n in sc.controllers if n != "oracle"]
    assert {"pid", "ipid", "ftc", "ftc_obs", "ftc_ekf"} <= set(names)
    for name in names:
        ctrl, layer = _built(sc, name)
        found = [type(o).__name__ for o in _reachable(ctrl) if isinstance(o, TRUTH_TYPES)]
        assert found == [], (name, found)
        assert layer not in _reachable(ctrl)
    oracle, layer = _built(sc, "oracle")
    graph = _reachable(oracle)
    assert any(isinstance(o, TruthHandle) for o in graph)  # the walk can find it
    assert layer in graph


def test_a_truth_handle_is_refused_by_any_other_controller():
    sc = load_scenario(SCENARIOS / "case2.toml")
    link = ReferencePlantLink(sc.robot, sc.initial, sc.rk4_step_s)
    layer = FaultLayer(link, sc.faults, sc.dt_s, sc.robot)
    handle = TruthHandle(layer, sc.robot)
    for name in ("ftc", "ftc_obs", "pid"):
        with pytest.raises(ValueError, match="only an oracle takes the truth handle"):
            FusedController(sc.controller(name), sc.trajectory, sc.dt_s, None, None, handle)
    with pytest.raises(ValueError, match="needs the runner's truth handle"):
        FusedController(sc.controller("oracle"), sc.trajectory, sc.dt_s, None, None, None)
    # the paper's controller has no way in at all
    with pytest.raises(TypeError):
        Controller(sc.controller("ftc"), sc.trajectory, sc.dt_s, handle)


def test_only_the_runner_makes_truth_handles():
    root = Path(__file__).resolve().parents[2]
    makers = [p.relative_to(root).as_posix()
              for d in ("wmr_hil", "bridges") for p in (root / d).rglob("*.py")
              if re.search(r"\bTruthHandle\(", p.read_text(encoding="utf-8"))]
    assert makers == ["wmr_hil/run/sensing.py"]


def test_the_oracle_reads_the_true_fault_and_plant():
    sc = load_scenario(SCENARIOS / "wheel_half_torque.toml")
    oracle, layer = _built(sc, "oracle")
    h = oracle.truth
    layer.begin_tick(9.0)
    (el, er), (bl, br) = h.actuator()
    assert (el, er) == (0.5, 1.0) and (bl, br) == (0.0, 0.0)
    assert h.plant("delta_mass_kg") == pytest.approx(3.0 * __import__("math").sin(0.5 * 9.0))
    layer.begin_tick(7.0)
    assert h.actuator()[0] == (1.0, 1.0)  # before the fault
