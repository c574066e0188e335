"""A plant exported by a real third-party exporter: PyDrive (tests/fmu_pythonfmu), built at
test time with pythonfmu (FMI 2.0 co-simulation), with the usual wheel convention and mm /
deg / rpm / mN.m, mapped by tests/fmu_pythonfmu/pydrive.toml: it runs case 1 as our own FMU
does, and a wrong mapping of it is refused by the motion probe (slow tier: building embeds
a Python interpreter, each step calls into Python)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import ROOT, run_cli

pytestmark = [pytest.mark.fmu, pytest.mark.slow]
pytest.importorskip("pythonfmu", reason="the fmu-export extra (pythonfmu) is not installed")
HERE = ROOT / "tests" / "fmu_pythonfmu"


@pytest.fixture(scope="module")
def pydrive(tmp_path_factory):
    out = tmp_path_factory.mktemp("pydrive")
    proc = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(HERE / "pydrive.py"),
                           "-d", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return out / "PyDrive.fmu"


def test_pythonfmu_plant_runs_case1_as_our_own_fmu(pydrive, tmp_path, monkeypatch):
    monkeypatch.setenv("WMR_HIL_PYDRIVE_FMU", str(pydrive))
    docs = {}
    for name, extra in (("own", ()), ("pydrive", ("--plant-config", str(HERE / "pydrive.toml")))):
        out = tmp_path / f"{name}.json"
        code, text, err = run_cli("run", "case1", "--controller", "ftc", "--duration", "8", "--json", str(out), *extra)
        assert code == 0, err
        docs[name] = json.loads(out.read_text())
    assert docs["pydrive"]["plant_info"]["fmu"]["model_name"] == "PyDrive"
    assert docs["pydrive"]["realisation"]["delta_mass_kg"]["how"] == "emulated"
    a, b = docs["own"]["controllers"]["ftc"], docs["pydrive"]["controllers"]["ftc"]
    for k in ("rmse_position_m", "max_position_error_m", "rmse_theta_rad"):
        assert abs(a[k] - b[k]) <= 1e-6 * abs(a[k]) + 1e-12, (k, a[k], b[k])


def test_a_wrong_mapping_of_the_pythonfmu_plant_is_refused(pydrive, tmp_path, monkeypatch):
    monkeypatch.setenv("WMR_HIL_PYDRIVE_FMU", str(pydrive))
    text = (HERE / "pydrive.toml").read_text()
    right = 'tau_left_nm = { variable = "torque_R_mNm", scale = 1000.0 }\ntau_right_nm = { variable = "torque_L_mNm", scale = 1000.0 }'
    assert right in text
    bad = tmp_path / "ours_convention.toml"  # our convention assumed: their left as our left
    bad.write_text(text.replace(right, 'tau_left_nm = { variable = "torque_L_mNm", scale = 1000.0 }\n'
                                       'tau_right_nm = { variable = "torque_R_mNm", scale = 1000.0 }'))
    code, out, err = run_cli("run", "case1", "--plant-config", str(bad), "--duration", "1")
    assert code == 2 and "commands.tau_left_nm / tau_right_nm" in err and "swapped wheels" in err, err
