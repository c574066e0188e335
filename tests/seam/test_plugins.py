"""A third-party distribution (tests/plugin_demo: ``wmr_hil_demo_plugin``) adds a link and a
drive profile through the entry-point groups alone, and every front end reaches them:
``run --plant demo``, ``validate`` (the link's own config file kind), ``bridge demo``
and ``drives check`` on a link config of the new profile. Nothing in wmr-hil names them.

The plugin is installed with pip into a temporary folder (``--no-deps
--no-build-isolation --target``) and put on ``PYTHONPATH`` of ``python -m wmr_hil.cli``
subprocesses: the test venv itself is not changed."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT
from wmr_hil.resources import config_path

PLUGIN = ROOT / "tests" / "plugin_demo"
TIMEOUT_S = 60
#: the install (about 5 s) and ten CLI processes: about 35 s on a loaded 2-core machine
slow = pytest.mark.slow


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory):
    """The plugin installed into a folder of its own (built from a copy of its source,
    so no build files land in the repository)."""
    base = tmp_path_factory.mktemp("plugin")
    src = base / "src"
    shutil.copytree(PLUGIN, src, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    target = base / "site"
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
         "--no-index", "--target", str(target), str(src)],
        capture_output=True, text=True, timeout=TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr
    return target


def cli(plugin_path: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(plugin_path), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.run([sys.executable, "-m", "wmr_hil.cli", *args], capture_output=True,
                          text=True, timeout=TIMEOUT_S, env=env, cwd=cwd)


@slow
def test_the_demo_link_is_a_plant_a_config_kind_and_a_bridge(plugin_path, tmp_path):
    demo = tmp_path / "bench.toml"
    demo.write_text('[demo_plant]\nlabel = "bench 1"\n')
    p = cli(plugin_path, "run", "case1", "--plant", "demo", "--plant-config", str(demo),
            "--controller", "ftc", "--duration", "0.2")
    assert p.returncode == 0, p.stderr
    assert "plant 'demo'" in p.stdout and "demo plant 'bench 1'" in p.stdout
    # its flags are the ones it declares: no transport file
    p = cli(plugin_path, "run", "case1", "--plant", "demo", "--link-config", str(demo))
    assert p.returncode == 2 and "--link-config: plant 'demo' has no transport" in p.stderr
    p = cli(plugin_path, "validate", str(demo))
    assert p.returncode == 0, p.stderr
    assert f"{demo}: ok (demo plant file)" in p.stdout and "demo plant 'bench 1'" in p.stdout
    demo.write_text('[demo_plant]\nlabel = "bench 1"\nspeed = 3\n')
    p = cli(plugin_path, "validate", str(demo))
    assert p.returncode == 2 and "demo_plant: unknown key(s) speed" in p.stderr
    p = cli(plugin_path, "bridge", "demo", "--help")
    assert p.returncode == 0 and "--steps" in p.stdout, p.stderr
    p = cli(plugin_path, "bridge", "demo", "--steps", "10")
    assert p.returncode == 0 and "demo node: 10 steps" in p.stdout, p.stderr


def test_without_the_plugin_the_name_is_refused():
    p = subprocess.run([sys.executable, "-m", "wmr_hil.cli", "run", "case1", "--plant", "demo"],
                       capture_output=True, text=True, timeout=TIMEOUT_S)
    assert p.returncode == 2 and "invalid choice: 'demo'" in p.stderr


@slow
@pytest.mark.can
def test_the_demo_drive_profile_is_reached_by_drives_check(plugin_path, tmp_path):
    pytest.importorskip("canopen")
    text = config_path("can", "cia402.toml").read_text(encoding="utf-8")
    eds = config_path("can", "drives", "cia402_generic.eds")
    assert 'profile = "cia402"' in text and 'eds = "drives/cia402_generic.eds"' in text
    cfg = tmp_path / "demo402.toml"
    cfg.write_text(text.replace('profile = "cia402"', 'profile = "demo402"')
                   .replace("[cia402]", "[demo402]")
                   .replace('eds = "drives/cia402_generic.eds"', f'eds = "{eds.as_posix()}"'))
    p = cli(plugin_path, "validate", str(cfg))
    assert p.returncode == 0 and "ok (CAN link config" in p.stdout, p.stderr
    p = cli(plugin_path, "drives", "check", "--link-config", str(cfg), "--plant", "reference")
    assert p.returncode == 0, p.stderr
    assert "profile demo402" in p.stdout and "all drives brought up" in p.stdout
    p = cli(plugin_path, "bridge", "--help")
    assert p.returncode == 0 and "demo402" in p.stdout and "demo plugin's" in p.stdout, p.stderr
