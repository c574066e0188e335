"""The registries are the one list of names: docs/extending.md's table of built-ins is held
against them, and every registry resolves its built-ins and refuses an unknown name by
naming the known ones."""

from __future__ import annotations

import re

import pytest

from conftest import ROOT
from wmr_hil.bridges.can.registry import DRIVE_PROFILES
from wmr_hil.exceptions import LinkInitializationError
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
