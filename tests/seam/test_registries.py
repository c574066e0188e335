"""The registries are the one list of names: docs/extending.md's table of built-ins is held
against them, and every registry resolves its built-ins and refuses an unknown name by
naming the known ones. A link added to ``LINKS`` (here patched into its built-in table, as
an entry point would add it) is a ``--plant`` choice, a ``bridge`` subcommand, a
``validate`` recogniser and a flag check, from what its class declares; the seam's optional
capabilities are declared (protocols, ABC members), never probed."""

from __future__ import annotations

import math
import random
import re
import sys

import pytest

from conftest import ROOT, run_cli
from wmr_hil.bridges.can.registry import DRIVE_PROFILES
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.exceptions import LinkConfigError, LinkInitializationError, UnsupportedChannelError
from wmr_hil.seam.faults import FaultLayer, FaultSpec, _Active
from wmr_hil.seam.frames import BusFaultCapable, FrameFault, FrameFaultCapable, FrameFaultSpec
from wmr_hil.seam.link import ConfigKind, Link, link_options, make_link
from wmr_hil.seam.reference import ReferencePlantLink
from wmr_hil.seam.registry import LINKS, TELEMETRY

REGISTRIES = {"link": LINKS, "drive profile": DRIVE_PROFILES, "telemetry sink": TELEMETRY}


def _doc_table() -> dict[str, tuple[str, set[str]]]:
    """extension -> (entry-point group, built-in names) from docs/extending.md's table."""
    out = {}
    for line in (ROOT / "docs" / "extending.md").read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0] in REGISTRIES:
            out[cells[0]] = (cells[1].strip("`"), set(re.findall(r"`([\w-]+)`", cells[3])))
    return out


def test_the_docs_table_lists_exactly_the_registries_built_ins_and_groups():
    table = _doc_table()
    assert set(table) == set(REGISTRIES)
    for kind, reg in REGISTRIES.items():
        group, names = table[kind]
        assert group == reg.group, kind
        assert names == set(reg.builtin_names()), kind


@pytest.mark.parametrize("kind", sorted(REGISTRIES))
def test_an_unknown_name_is_refused_naming_the_field_and_the_known_ones(kind):
    reg = REGISTRIES[kind]
    with pytest.raises(LinkInitializationError) as ei:
        reg.load("no_such_thing")
    msg = str(ei.value)
    assert reg.field in msg and "'no_such_thing'" in msg
    for name in reg.builtin_names():
        assert name in msg


def test_every_built_in_target_names_a_module_and_an_attribute():
    for reg in REGISTRIES.values():
        for name in reg.builtin_names():
            module, sep, attr = reg.target(name).partition(":")
            assert sep and module.startswith("wmr_hil.") and attr.isidentifier(), (name, reg.target(name))


def test_the_built_in_links_and_profiles_resolve_to_their_classes():
    pytest.importorskip("can")
    pytest.importorskip("canopen")
    for name in LINKS.builtin_names():
        cls = LINKS.load(name)
        assert cls.name == name
    for name in DRIVE_PROFILES.builtin_names():
        assert DRIVE_PROFILES.load(name).name == name


class ToyLink(ReferencePlantLink):
    """The reference plant under a new name, with a config kind and a node of its own."""

    name = "toy"
    cli_options = {"plant_config": "plant_config"}
    config_kinds = (ConfigKind("toy file", "a toy file ([toy])", all_of=frozenset({"toy"})),)
    node_cli = f"{__name__}:register_toy_node"

    def __init__(self, robot, initial, rk4_step_s=1e-3, dt_s=None, mode="lockstep",
                 plant_config=None):
        super().__init__(robot, initial, rk4_step_s, dt_s, mode)

    @classmethod
    def check_config(cls, path):
        return {"kind": "toy file", "lines": ["a toy"], "warnings": []}


def register_toy_node(subparsers):
    p = subparsers.add_parser("toy", help="serve the toy plant")
    p.set_defaults(func=lambda args: print("toy node") or 0)


@pytest.fixture
def toy(monkeypatch):
    assert sys.modules[__name__].ToyLink is ToyLink
    monkeypatch.setitem(LINKS.builtins, "toy", f"{__name__}:ToyLink")
    return ToyLink


def test_a_registered_link_reaches_every_front_end(toy, tmp_path):
    code, out, _ = run_cli("run", "--help")
    assert code == 0 and "--plant {" in out and "toy" in out.split("--plant {")[1].split("}")[0]
    code, out, err = run_cli("bridge", "toy")
    assert code == 0 and "toy node" in out, err
    f = tmp_path / "t.toml"
    f.write_text("[toy]\nsize = 1\n")
    code, out, err = run_cli("validate", str(f))
    assert code == 0 and ": ok (toy file)" in out and "a toy" in out, err
    code, out, err = run_cli("run", "case1", "--plant", "toy", "--duration", "0.05")
    assert code == 0 and "plant 'toy'" in out, err
    # the flags it does not declare are refused, naming the links that take them
    code, _, err = run_cli("run", "case1", "--plant", "toy", "--link-config", str(f))
    assert code == 2 and "--link-config: plant 'toy' has no transport" in err
    assert "--plant can or ros2 or zenoh" in err
    code, _, err = run_cli("run", "case1", "--plant", "toy", "--can-log", str(tmp_path / "x.blf"))
    assert code == 2 and "--can-log: plant 'toy' has no CAN bus to record" in err


def test_plant_choices_are_the_registry():
    code, _, err = run_cli("run", "case1", "--plant", "warp")
    assert code == 2
    for name in LINKS.names():
        assert name in err


def test_an_unknown_link_option_is_refused_by_name():
    assert link_options(ReferencePlantLink) == ("robot", "initial", "rk4_step_s", "dt_s", "mode")
    with pytest.raises(LinkConfigError) as ei:
        make_link("reference", robot=RobotParams(), initial=InitialState(), plant_config="x.toml")
    msg = str(ei.value)
    assert "plant 'reference': unknown option(s) plant_config" in msg
    assert "takes: dt_s, initial, mode, rk4_step_s, robot" in msg


def test_declared_capabilities_of_the_built_in_links():
    from wmr_hil.seam.link import link_class
    assert link_class("fmu").reusable and not link_class("reference").reusable
    assert link_class("reference").node_cli is None
    ref = make_link("reference", robot=RobotParams(), initial=InitialState())
    assert ref.parameters() is None and ref.rearm() is False
    assert not isinstance(ref, FrameFaultCapable) and not isinstance(ref, BusFaultCapable)
    pytest.importorskip("can")
    can_cls = link_class("can")
    assert issubclass(can_cls, Link) and can_cls.cli_options["can_log"] == "log_file"
    assert {k.label for k in can_cls.config_kinds} == {"CAN link config", "CAN database"}


class WallFrames(ReferencePlantLink):
    """A wall-clock plant that applies frame faults itself (the capability, no bus)."""

    time_mode = "wall"

    def install_frame_faults(self, rx, tx):
        self.rx, self.tx = list(rx), list(tx)
        return {"rx_loss": 0}

    def set_fault_time(self, t_s):
        self.t_fault = t_s


def test_frame_faults_are_handed_as_the_public_spec():
    link = WallFrames(RobotParams(), InitialState())
    assert isinstance(link, FrameFaultCapable) and not isinstance(link, BusFaultCapable)
    faults = [FaultSpec("bus", "loss", start_s=0.1, end_s=0.2, probability=0.5, seed=4),
              FaultSpec("bus", "reorder", probability=1.0, seed=2)]
    layer = FaultLayer(link, faults, 1e-3)
    assert layer.frame_level
    assert [(s.kind, s.direction) for s in link.rx] == [("loss", "rx"), ("reorder", "rx")]
    assert [(s.kind, s.direction) for s in link.tx] == [("loss", "tx")]
    assert link.rx[0] == FrameFaultSpec("loss", "rx", 0.1, 0.2, 0.5, 1, 0.0, 4)
    layer.begin_tick(0.15)
    assert link.t_fault == 0.15
    # bus-level kinds need a link that declares them
    with pytest.raises(UnsupportedChannelError, match="exist only on a CAN bus"):
        FaultLayer(ReferencePlantLink(RobotParams(), InitialState()),
                   [FaultSpec("bus", "bus_off", start_s=0.1)], 1e-3)


@pytest.mark.parametrize("kind, burst", [("loss", 1), ("burst_loss", 3), ("loss", 2)])
def test_a_frame_fault_decides_as_the_fault_layer_did(kind, burst):
    """The running state a bus uses draws the same stream as the layer's own (seed*2 +
    stream, rx = 1, tx = 0): the same frames lost."""
    for direction, stream in (("rx", 1), ("tx", 0)):
        old = _Active(FaultSpec("bus", kind, probability=0.3, burst_length=burst, seed=7), 1e-3,
                      stream)
        new = FrameFaultSpec(kind, direction, probability=0.3, burst_length=burst, seed=7).start()
        assert isinstance(new, FrameFault) and new.active(0.0) and not new.active(math.inf)
        assert [old.lost() for _ in range(500)] == [new.lost() for _ in range(500)]
    assert random.Random(15).random() == FrameFaultSpec("loss", "rx", seed=7).start().rng.random()


def test_a_frame_fault_spec_refuses_what_it_cannot_be():
    with pytest.raises(ValueError, match="frame fault kind: 'bus_off'"):
        FrameFaultSpec("bus_off", "rx")
    with pytest.raises(ValueError, match="direction"):
        FrameFaultSpec("loss", "up")  # type: ignore[arg-type]
