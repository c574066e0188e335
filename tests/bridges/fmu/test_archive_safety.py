"""Archive safety: an FMU whose entries leave the extraction folder (relative or absolute)
or that unpacks far beyond its size (a bomb) is refused before anything is extracted,
exit 2 naming the entry (issue 19)."""

from __future__ import annotations

import zipfile

import pytest

from conftest import run_cli
from wmr_hil.bridges.fmu import FmuLink
from wmr_hil.bridges.fmu.archive import MAX_RATIO
from wmr_hil.exceptions import BadInputError
from wmr_hil.seam.fmubuild import ensure_fmu

pytestmark = pytest.mark.fmu


def crafted(tmp_path, name: str, data: bytes, method: int = zipfile.ZIP_DEFLATED):
    """Our own FMU (FMI 2.0) with one more entry."""
    src = ensure_fmu("2.0")
    out = tmp_path / "crafted.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for zi in zin.infolist():
            zout.writestr(zi, zin.read(zi))
        zout.writestr(zipfile.ZipInfo(name), data, compress_type=method)
    return out


def mapping(fmu, **fmu_keys):
    from wmr_hil.bridges.fmu.mapping import DEFAULT_PLANT_CONFIG
    import tomllib

    doc = tomllib.loads(DEFAULT_PLANT_CONFIG.read_text())
    doc["fmu"] = dict(doc["fmu"], path=str(fmu), **fmu_keys)
    return doc


@pytest.mark.parametrize("entry", ["/tmp/wmr-hil-evil.txt", "../evil.txt", "resources/../../evil.txt",
                                   "C:/evil.txt"])
def test_an_entry_outside_the_folder_is_refused_naming_it(tmp_path, entry):
    fmu = crafted(tmp_path, entry, b"x")
    with pytest.raises(BadInputError) as ei:
        FmuLink(plant_config=mapping(fmu))
    assert repr(entry) in str(ei.value) and "outside the folder" in str(ei.value)


def test_cli_exit_2_for_an_absolute_entry(tmp_path):
    fmu = crafted(tmp_path, "/tmp/wmr-hil-evil.txt", b"x")
    cfg = tmp_path / "m.toml"
    cfg.write_text(f'[fmu]\npath = "{fmu}"\n[commands]\ntau_left_nm = "tau_left_Nm"\n'
                   'tau_right_nm = "tau_right_Nm"\n[measurements]\nx_m = "x_m"\ny_m = "y_m"\n'
                   'theta_rad = "theta_rad"\nv_mps = "v_mps"\nomega_radps = "omega_radps"\n')
    code, out, err = run_cli("run", "case1", "--plant-config", str(cfg), "--duration", "0.1")
    assert code == 2 and "'/tmp/wmr-hil-evil.txt'" in err and "Traceback" not in err, err


def test_a_zero_filled_entry_is_refused_by_its_ratio(tmp_path):
    size = 8 << 20  # deflates some 1000 x: far beyond the default bound
    fmu = crafted(tmp_path, "resources/zeros.bin", bytes(size))
    with zipfile.ZipFile(fmu) as zf:
        zi = zf.getinfo("resources/zeros.bin")
    assert zi.file_size > MAX_RATIO * zi.compress_size
    with pytest.raises(BadInputError, match=r"entry 'resources/zeros.bin' unpacks to 8388608 bytes .*"
                                            r"fmu.max_ratio = 200\): refused as a likely archive bomb"):
        FmuLink(plant_config=mapping(fmu))
    # the bound is the user's: raised, it runs
    FmuLink(plant_config=mapping(fmu, max_ratio=1e6)).close()


def test_the_total_size_bound_is_configurable(tmp_path):
    fmu = crafted(tmp_path, "resources/noise.bin", bytes(range(256)) * 8192, zipfile.ZIP_STORED)  # 2 MB
    FmuLink(plant_config=mapping(fmu)).close()
    with pytest.raises(BadInputError, match=r"unpacks to 2\.\d MB, more than fmu.max_extract_mb = 1: refused"):
        FmuLink(plant_config=mapping(fmu, max_extract_mb=1))
    with pytest.raises(BadInputError, match=r"fmu.max_extract_mb: must be a number > 0, got -1"):
        FmuLink(plant_config=mapping(fmu, max_extract_mb=-1))
