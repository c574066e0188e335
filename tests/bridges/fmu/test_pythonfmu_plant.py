"""Plants exported by real third-party exporters (tests/fmu_pythonfmu), built at test time:
PyDrive with pythonfmu (FMI 2.0 co-simulation; the usual wheel convention, mm / deg / rpm /
mN.m) and PyDrive3 with pythonfmu3 (FMI 3.0 co-simulation; the usual convention with a
mirrored right motor and encoder, cm, a clockwise heading in degrees), each mapped by its
file: each runs case 1 as our own FMU does, and a wrong mapping of PyDrive is refused by
the motion probe (slow tier: building embeds a Python interpreter, each step calls into
Python)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import ROOT, run_cli

pytestmark = [pytest.mark.fmu, pytest.mark.slow]
HERE = ROOT / "tests" / "fmu_pythonfmu"
#: plant -> (exporter module, script, FMU name, mapping, the mapping's environment variable)
PLANTS = {"pydrive": ("pythonfmu", "pydrive.py", "PyDrive.fmu", "pydrive.toml", "WMR_HIL_PYDRIVE_FMU"),
          "pydrive3": ("pythonfmu3", "pydrive3.py", "PyDrive3.fmu", "pydrive3.toml", "WMR_HIL_PYDRIVE3_FMU")}


def build(name: str, out) -> str:
    exporter, script, fmu, _, _ = PLANTS[name]
    pytest.importorskip(exporter, reason=f"the fmu-export extra ({exporter}) is not installed")
    proc = subprocess.run([sys.executable, "-m", exporter, "build", "-f", str(HERE / script), "-d", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return str(out / fmu)


@pytest.fixture(scope="module")
def pydrive(tmp_path_factory):
    return build("pydrive", tmp_path_factory.mktemp("pydrive"))


@pytest.mark.parametrize("name", list(PLANTS))
def test_exported_plant_runs_case1_as_our_own_fmu(name, tmp_path, monkeypatch):
    _, _, _, mapping, env = PLANTS[name]
    monkeypatch.setenv(env, build(name, tmp_path))
    docs = {}
    for run, extra in (("own", ()), (name, ("--plant-config", str(HERE / mapping)))):
        out = tmp_path / f"{run}.json"
        code, text, err = run_cli("run", "case1", "--controller", "ftc", "--duration", "8", "--json", str(out), *extra)
        assert code == 0, err
        docs[run] = json.loads(out.read_text())
    info = docs[name]["plant_info"]["fmu"]
    assert info["model_name"] == PLANTS[name][2][:-4] and info["fmi_version"] == ("3.0" if name == "pydrive3" else "2.0")
    assert docs[name]["realisation"]["delta_mass_kg"]["how"] == "emulated"
    a, b = docs["own"]["controllers"]["ftc"], docs[name]["controllers"]["ftc"]
    for k in ("rmse_position_m", "max_position_error_m", "rmse_theta_rad"):
        assert abs(a[k] - b[k]) <= 1e-6 * abs(a[k]) + 1e-12, (k, a[k], b[k])


def test_a_wrong_mapping_of_the_pythonfmu_plant_is_refused(pydrive, tmp_path, monkeypatch):
    monkeypatch.setenv("WMR_HIL_PYDRIVE_FMU", pydrive)
    text = (HERE / "pydrive.toml").read_text()
    right = 'tau_left_nm = { variable = "torque_R_mNm", scale = 1000.0 }\ntau_right_nm = { variable = "torque_L_mNm", scale = 1000.0 }'
    assert right in text
    bad = tmp_path / "ours_convention.toml"  # our convention assumed: their left as our left
    bad.write_text(text.replace(right, 'tau_left_nm = { variable = "torque_L_mNm", scale = 1000.0 }\n'
                                       'tau_right_nm = { variable = "torque_R_mNm", scale = 1000.0 }'))
    code, out, err = run_cli("run", "case1", "--plant-config", str(bad), "--duration", "1")
    assert code == 2 and "commands.tau_left_nm / tau_right_nm" in err and "swapped wheels" in err, err
