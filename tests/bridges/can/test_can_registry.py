"""The drive-profile registry, the profile contract and the link's port (issue 18)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from wmr_hil.bridges.can import CanLink
from wmr_hil.bridges.can.port import LinkPort
from wmr_hil.bridges.can.profile import DriveProfile
from wmr_hil.bridges.can.registry import DRIVE_PROFILES, profile_class
from wmr_hil.exceptions import LinkConfigError

pytestmark = pytest.mark.can

CAN_DIR = Path(__file__).resolve().parents[3] / "bridges" / "can"
PROFILE_DIRS = ("wmr", "cia402", "odrive")


def test_the_built_in_profiles_are_drive_profiles_in_their_declared_order():
    assert DRIVE_PROFILES.names()[:3] == ["wmr", "cia402", "odrive"]
    assert DRIVE_PROFILES.group == "wmr_hil.drive_profile"
    for name in ("wmr", "cia402", "odrive"):
        cls = profile_class(name)
        assert issubclass(cls, DriveProfile) and cls.name == name
    assert profile_class("wmr").bridge_command() == "can"
    assert profile_class("wmr").process_command() == "node"
    assert profile_class("cia402").SECTIONS == ("cia402", "wheels", "pose", "sim")
    assert profile_class("odrive").DEFAULT_LINK_CONFIG == "odrive.toml"


def test_an_unknown_link_option_is_refused_by_name():
    with pytest.raises(LinkConfigError, match=r"unknown option\(s\) no_such_option; .*response_timeout_s"):
        CanLink(no_such_option=1, channel="registry-unknown-option")


def test_the_link_offers_the_port_its_profile_uses():
    link = CanLink(plant="reference", channel="registry-port")
    try:
        assert isinstance(link, LinkPort)
        assert link.profile.link is link and link.failure is None
    finally:
        link.shutdown()


def _imports(path: Path) -> set[str]:
    """The wmr_hil.bridges.can modules ``path`` imports (relative imports resolved)."""
    pkg = ["wmr_hil", "bridges", "can", *path.relative_to(CAN_DIR).parent.parts]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                out.add(".".join(base + ([node.module] if node.module else [])))
            elif node.module:
                out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m.startswith("wmr_hil.bridges.can")}


def test_shared_modules_import_no_profile_and_profiles_not_each_other():
    for f in CAN_DIR.rglob("*.py"):
        rel = f.relative_to(CAN_DIR)
        mine = rel.parts[0] if len(rel.parts) > 1 else None
        for m in _imports(f):
            parts = m.split(".")
            other = parts[3] if len(parts) > 3 and parts[3] in PROFILE_DIRS else None
            if other is None or other == mine:
                continue
            assert rel.as_posix() == "__init__.py", f"{rel} imports {m}"  # the facade only
