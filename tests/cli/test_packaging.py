"""The wheel: everything it needs inside the one package, found through importlib.resources,
so an installed wmr-hil runs from any folder; nothing bare (``bridges``) in site-packages."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import venv
import zipfile
from pathlib import Path

import pytest

from conftest import ROOT

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
SETUP = PYPROJECT["tool"]["setuptools"]


def _mapped_packages() -> set[str]:
    """Every folder with an __init__.py under a package-dir root, by its installed name."""
    out = set()
    for name, folder in SETUP["package-dir"].items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base)
            out.add(".".join((name, *rel.parts)) if rel.parts else name)
    return out


def test_every_package_folder_is_listed_in_pyproject():
    missing = sorted(_mapped_packages() - set(SETUP["packages"]))
    assert not missing, f"pyproject.toml [tool.setuptools] packages misses {missing}"


def test_packaged_data_is_found_without_the_repository():
    from wmr_hil import resources
    assert (resources.config_path("robot.toml")).is_file()
    assert (resources.config_path("can", "wmr.dbc")).is_file()
    assert (resources.fmu_sources_dir() / "wmr_plant.c").is_file()
    assert {"case1", "case2"} <= set(resources.packaged_scenarios())


def test_scenario_by_packaged_name_and_unknown_name_is_exit_2(tmp_path, monkeypatch):
    from conftest import run_cli
    monkeypatch.chdir(tmp_path)
    code, out, _ = run_cli("scenarios")
    assert code == 0 and "case2" in out and "case1" in out
    code, out, err = run_cli("validate", "case2")
    assert code == 0, err
    code, _, err = run_cli("validate", "no_such_scenario")
    assert code == 2 and "no_such_scenario" in err and "case2" in err


def _build_wheel(out: Path) -> Path:
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                    "-q", "-w", str(out), str(ROOT)], check=True, capture_output=True, text=True)
    (whl,) = out.glob("wmr_hil-*.whl")
    return whl


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    return _build_wheel(tmp_path_factory.mktemp("wheel"))


@pytest.mark.slow
def test_wheel_contents(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.startswith("wmr_hil-")}
    assert tops == {"wmr_hil"}, f"the wheel installs top-level {sorted(tops)}"
    for want in ("wmr_hil/bridges/fmu/__init__.py", "wmr_hil/bridges/fmu/link.py",
                 "wmr_hil/bridges/zenoh/__main__.py", "wmr_hil/configs/robot.toml",
                 "wmr_hil/configs/scenarios/case2.toml", "wmr_hil/configs/can/wmr.dbc",
                 "wmr_hil/configs/plants/wmr_plant_fmi2.toml",
                 "wmr_hil/configs/zenoh/session.json5", "wmr_hil/fmus/wmr_plant/wmr_plant.c",
                 "wmr_hil/fmus/wmr_plant/modelDescription_fmi3.xml"):
        assert want in names, want


@pytest.mark.slow
@pytest.mark.fmu
def test_wheel_in_a_fresh_venv_runs_the_main_job_from_an_empty_folder(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel)], check=True,
                   capture_output=True, text=True, timeout=900)
    work = tmp_path / "empty"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["WMR_HIL_FMU_DIR"] = str(tmp_path / "fmus")
    env["MPLBACKEND"] = "Agg"
    r = subprocess.run([str(env_dir / "bin" / "wmr-hil"), "compare", "case2", "--json", "out.json"],
                       cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ftc" in r.stdout and "case2" in r.stdout
    assert (work / "out.json").is_file()
    # the installed package is the one that ran, and no bare 'bridges' is importable
    r = subprocess.run([str(py), "-c", "import wmr_hil, importlib.util as u; "
                        "print(wmr_hil.__file__); print(u.find_spec('bridges'))"],
                       cwd=work, env=env, capture_output=True, text=True, check=True)
    lines = r.stdout.split()
    assert str(env_dir) in lines[0] and lines[1] == "None"
    r = subprocess.run([str(env_dir / "bin" / "wmr-hil"), "scenarios"], cwd=work, env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0 and "case2" in r.stdout, r.stderr
    # with the transport and MCAP extras: the node entry points by their installed name
    # (python -m wmr_hil.bridges.<x>), a CAN run on the packaged DBC, an MCAP recording
    subprocess.run([str(py), "-m", "pip", "install", "-q", f"{wheel}[can,zenoh,mcap]"], check=True,
                   capture_output=True, text=True, timeout=900)
    for mod in ("wmr_hil.bridges.can", "wmr_hil.bridges.zenoh"):
        r = subprocess.run([str(py), "-m", mod, "--help"], cwd=work, env=env, capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0 and "usage" in r.stdout, r.stderr
    r = subprocess.run([str(env_dir / "bin" / "wmr-hil"), "run", "case1", "--plant", "can",
                        "--duration", "0.2", "--record", "rec", "--format", "mcap"],
                       cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (work / "rec" / "case1_ftc_can.mcap").stat().st_size > 0


def test_python_m_wmr_hil_bridges_runs_the_nodes_from_the_repository_and_elsewhere(tmp_path):
    # one import name: the nodes run as wmr_hil.bridges.<x> from the checkout and from any
    # folder (tests/test_layout.py checks nothing runs or imports them as bridges.<x>)
    for cwd in (ROOT, tmp_path):
        for mod in ("wmr_hil.bridges.can", "wmr_hil.bridges.zenoh"):
            r = subprocess.run([sys.executable, "-m", mod, "--help"], cwd=cwd, capture_output=True,
                               text=True, timeout=120)
            assert r.returncode == 0 and "usage" in r.stdout, r.stderr
    # outside the checkout, the folder name is not a package of its own
    r = subprocess.run([sys.executable, "-c", "import importlib.util as u; print(u.find_spec('bridges'))"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=60, check=True)
    assert r.stdout.strip() == "None"
