"""The plant FMUs: build, cache, validity, standalone simulation, sources that compile."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from wmr_hil.seam import fmubuild
from wmr_hil.seam.fmubuild import build_fmus, cache_root, ensure_fmu

REPO = Path(__file__).resolve().parents[2]
VERSIONS = ("2.0", "3.0")


@pytest.fixture(scope="session")
def own_fmus() -> dict[str, Path]:
    """Both FMUs, from the cache (built at most once per source hash)."""
    return {v: ensure_fmu(v) for v in VERSIONS}


@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_passes_fmpy_validation(own_fmus, version):
    assert validate_fmu(str(own_fmus[version])) == []
    md = read_model_description(str(own_fmus[version]))
    assert md.fmiVersion == version
    # co-simulation both; Model Exchange too for FMI 2.0 (issue 19: integrated by the link)
    assert md.coSimulation is not None and (md.modelExchange is not None) == (version == "2.0")


@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_layout_binary_and_sources(own_fmus, version):
    names = set(zipfile.ZipFile(own_fmus[version]).namelist())
    plat = "linux64" if version == "2.0" else "x86_64-linux"
    assert f"binaries/{plat}/wmr_plant.so" in names
    wrapper = "fmi2_wrapper.c" if version == "2.0" else "fmi3_wrapper.c"
    assert {"sources/wmr_plant.c", "sources/wmr_plant.h", f"sources/{wrapper}"} <= names
    md = read_model_description(str(own_fmus[version]))
    (bc,) = md.buildConfigurations
    assert bc.modelIdentifier == "wmr_plant"
    assert bc.sourceFileSets[0].sourceFiles == ["wmr_plant.c", wrapper]
    if version == "3.0":
        assert "sources/buildDescription.xml" in names
    else:
        assert "sources/buildDescription.xml" not in names  # FMI 2: <SourceFiles> instead


@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_fmu_sources_compile_without_fmpy(own_fmus, version, tmp_path):
    """Another importer: the declared sources + sources/ as the only include dir."""
    with zipfile.ZipFile(own_fmus[version]) as zf:
        zf.extractall(tmp_path)
    shutil.rmtree(tmp_path / "binaries")
    md = read_model_description(str(tmp_path))
    files = [str(tmp_path / "sources" / f) for f in md.buildConfigurations[0].sourceFileSets[0].sourceFiles]
    plat = "linux64" if version == "2.0" else "x86_64-linux"
    out = tmp_path / "binaries" / plat / "wmr_plant.so"
    out.parent.mkdir(parents=True)
    proc = subprocess.run(["gcc", "-O2", "-fPIC", "-shared", "-ffp-contract=off",
                           f"-I{tmp_path / 'sources'}", *files, "-o", str(out), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    res = _constant_torque_run(str(tmp_path), 2.0, 1.0)
    assert res["v_mps"][-1] == pytest.approx(2.0, abs=1e-12)


def _constant_torque_run(fmu: str, tl: float, tr: float, stop: float = 1.0):
    inputs = np.array([(0.0, tl, tr), (stop, tl, tr)],
                      dtype=[("time", float), ("tau_left_Nm", float), ("tau_right_Nm", float)])
    return simulate_fmu(fmu, stop_time=stop, step_size=1e-3, output_interval=1e-3, input=inputs,
                        output=["x_m", "theta_rad", "v_mps", "omega_radps", "wheel_left_radps",
                                "wheel_right_radps"])


@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_simulate_fmu_standalone_matches_analytic(own_fmus, version):
    tl, tr = 2.0, 1.0  # N.m
    m, inertia, r, R = 15.0, 2.5, 0.1, 0.5  # Table 1 = the FMU's defaults
    res = _constant_torque_run(str(own_fmus[version]), tl, tr)
    t = res["time"]
    assert t[-1] == pytest.approx(1.0)
    vdot = (tl + tr) / (r * m)
    wdot = R * (tl - tr) / (r * inertia)  # paper convention: left torque yaws positive
    np.testing.assert_allclose(res["v_mps"], vdot * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["omega_radps"], wdot * t, rtol=0, atol=1e-12)
    # RK4 is exact for the quadratic heading
    np.testing.assert_allclose(res["theta_rad"], 0.5 * wdot * t**2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["wheel_left_radps"], (res["v_mps"] + R * res["omega_radps"]) / r, atol=1e-12)
    np.testing.assert_allclose(res["wheel_right_radps"], (res["v_mps"] - R * res["omega_radps"]) / r, atol=1e-12)
    assert res["x_m"][-1] > 0


@pytest.mark.fmu
def test_built_fmus_live_outside_the_tree(own_fmus):
    for p in own_fmus.values():
        assert cache_root().resolve() in p.resolve().parents
        if REPO in p.resolve().parents:  # e.g. CI's build/ folder: must be git-ignored
            ignored = subprocess.run(["git", "check-ignore", "-q", str(p)], cwd=REPO)
            assert ignored.returncode == 0, f"{p} is inside the work tree and not ignored"
    tracked = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True).stdout.split()
    assert not [f for f in tracked if f.endswith((".fmu", ".so"))]


def test_cache_dir_from_env(monkeypatch, tmp_path):
    monkeypatch.setenv("WMR_HIL_FMU_DIR", str(tmp_path / "c"))
    assert cache_root() == tmp_path / "c"
    monkeypatch.delenv("WMR_HIL_FMU_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert cache_root() == tmp_path / "x" / "wmr-hil" / "fmus"


@pytest.mark.fmu
def test_build_is_reused_when_hash_matches_and_redone_on_force(tmp_path, monkeypatch):
    first = build_fmus(tmp_path)
    assert set(first) == set(VERSIONS) and all(p.is_file() for p in first.values())
    calls = []
    real = fmubuild.build_fmu
    monkeypatch.setattr(fmubuild, "build_fmu", lambda *a, **k: calls.append(a) or real(*a, **k))
    assert build_fmus(tmp_path) == first
    assert calls == []  # reused, nothing compiled
    build_fmus(tmp_path, force=True)
    assert len(calls) == 2
    # a stale stamp (other source hash) forces a rebuild too
    (tmp_path / fmubuild.STAMP).write_text('{"hash": "stale"}')
    build_fmus(tmp_path)
    assert len(calls) == 4


@pytest.mark.fmu  # the hash covers the compiler's version
def test_source_hash_follows_the_sources(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(fmubuild.SOURCE_DIR, src)
    h0 = fmubuild.source_hash(src)
    assert h0 == fmubuild.source_hash(fmubuild.SOURCE_DIR)
    with open(src / "wmr_plant.c", "a") as f:
        f.write("\n/* changed */\n")
    assert fmubuild.source_hash(src) != h0


@pytest.mark.fmu
def test_two_processes_racing_both_get_a_whole_fmu(tmp_path):
    code = ("import sys; from pathlib import Path; from wmr_hil.seam.fmubuild import build_fmus; "
            "from fmpy.validation import validate_fmu; "
            "p = build_fmus(Path(sys.argv[1]), force=True); "
            "assert all(validate_fmu(str(f)) == [] for f in p.values())")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = [subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], env=env, cwd=REPO,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    assert sorted(f.name for f in tmp_path.iterdir()) == [
        fmubuild.STAMP, "wmr_plant_fmi2.fmu", "wmr_plant_fmi3.fmu"]  # no temp leftovers
    assert validate_fmu(str(tmp_path / "wmr_plant_fmi2.fmu")) == []


def test_ensure_fmu_rejects_unknown_version():
    with pytest.raises(ValueError, match=r"fmi_version: must be one of 2\.0, 3\.0, got '1\.0'"):
        ensure_fmu("1.0")


@pytest.mark.fmu
def test_compile_error_is_reported_with_compiler_output(tmp_path):
    src = tmp_path / "broken"
    shutil.copytree(fmubuild.SOURCE_DIR, src)
    (src / "wmr_plant.c").write_text("this is not C;\n")
    with pytest.raises(fmubuild.FmuBuildError, match=r"(?s)building wmr_plant \(FMI 2\.0\).*failed.*error"):
        fmubuild.build_fmu(src, "2.0", tmp_path / "out" / "x.fmu")
    assert not (tmp_path / "out" / "x.fmu").exists()
    assert list((tmp_path / "out").iterdir()) == []  # the temp build dir is gone


@pytest.mark.fmu
@pytest.mark.parametrize("version", VERSIONS)
def test_fmpy_can_rebuild_the_binary_from_the_fmu_sources(own_fmus, version, tmp_path):
    """fmpy's own importer-side build (CMake) from sources/ + the declared source list."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed: fmpy.build.build_platform_binary needs it")
    from fmpy.build import build_platform_binary

    with zipfile.ZipFile(own_fmus[version]) as zf:
        zf.extractall(tmp_path / "fmu")
    shutil.rmtree(tmp_path / "fmu" / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(tmp_path / "fmu", build_dir=tmp_path / "build")
    res = _constant_torque_run(str(tmp_path / "fmu"), 2.0, 1.0)
    assert res["v_mps"][-1] == pytest.approx(2.0, abs=1e-12)
