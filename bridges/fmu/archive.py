"""The FMU file: find it, read its model description, check it can be co-simulated here,
extract and load its binary."""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wmr_hil.exceptions import LinkConfigError, LinkInitializationError

from .mapping import PlantMapping


@dataclass(frozen=True)
class FmuInfo:
    """What the mapping's FMU file is (checked: an FMI 2.0/3.0 co-simulation FMU)."""

    file: Path
    model_description: Any
    fmi_version: str  # "2.0" | "3.0"
    model_identifier: str
    binary: str  # archive member of this platform's shared library
    interface: str = "co-simulation"  # or "model-exchange" (integrated by the link: me.py)


def inspect_fmu(mp: PlantMapping) -> FmuInfo:
    """Find and check the mapping's FMU (file, archive, model description, version).
    Each refusal is a :class:`LinkConfigError` (bad input, exit 2)."""
    import fmpy
    from fmpy import read_model_description

    where = f"{mp.source}: fmu.path"
    fmu_file = Path(mp.fmu_file())
    if not fmu_file.is_file():
        raise LinkConfigError(f"{where}: FMU file '{fmu_file}' not found")
    if not zipfile.is_zipfile(fmu_file):
        raise LinkConfigError(f"{where}: '{fmu_file}' is not an FMU (not a ZIP archive)")
    check_archive(fmu_file, where, mp.max_extract_mb, mp.max_ratio)
    try:
        md = read_model_description(str(fmu_file), validate=False)
    except Exception as exc:
        raise LinkConfigError(
            f"{where}: '{fmu_file}' is corrupt: cannot read modelDescription.xml: {exc}") from exc
    version = md.fmiVersion or "?"
    major = version.split(".")[0]
    if major not in ("2", "3"):
        raise LinkConfigError(f"{where}: '{fmu_file}' is FMI {version}; FmuLink supports FMI 2.0 and 3.0")
    if mp.fmi_version is not None and mp.fmi_version.split(".")[0] != major:
        raise LinkConfigError(
            f"{mp.source}: fmu.fmi_version: mapping says {mp.fmi_version!r} but '{fmu_file}' is FMI {version}")
    offers = {"co-simulation": md.coSimulation, "model-exchange": md.modelExchange}
    interface = mp.interface or "co-simulation"  # Model Exchange: the user's choice (and solver)
    if mp.interface is None and md.coSimulation is None:
        raise LinkConfigError(
            f"{where}: '{fmu_file}' ({md.modelName}) is a Model Exchange FMU only; FmuLink needs a "
            f"Co-Simulation FMU, or [fmu] interface = \"model-exchange\" to integrate it between ticks "
            f"(solver = \"cvode\" | \"euler\" | \"rk4\")")
    if offers[interface] is None:
        have = [k for k, v in offers.items() if v is not None]
        raise LinkConfigError(f"{mp.source}: fmu.interface: {interface!r}, but '{fmu_file}' ({md.modelName}) "
                              f"offers only {', '.join(have) or 'neither'}")
    if interface == "model-exchange" and major != "2":
        raise LinkConfigError(f"{mp.source}: fmu.interface: Model Exchange is supported for FMI 2.0 FMUs; "
                              f"'{fmu_file}' is FMI {version} (use its co-simulation interface if it has one)")
    ident = offers[interface].modelIdentifier
    plat = fmpy.platform if major == "2" else fmpy.platform_tuple
    binary = f"binaries/{plat}/{ident}{fmpy.sharedLibraryExtension}"
    return FmuInfo(fmu_file, md, "2.0" if major == "2" else "3.0", ident, binary, interface)


#: archive bounds (``[fmu] max_extract_mb``, ``max_ratio``): what an FMU may unpack to in
#: all, and how far one entry of more than RATIO_FLOOR_B bytes may have been compressed
#: (an FMU's binaries and XML compress 2 to 20 times; a zero-filled bomb over 1000 times)
MAX_EXTRACT_MB = 1024.0
MAX_RATIO = 200.0
RATIO_FLOOR_B = 1 << 20


def check_archive(path: Path, where: str, max_mb: float = MAX_EXTRACT_MB,
                  max_ratio: float = MAX_RATIO) -> None:
    """Refuse, before anything is extracted, an archive with an entry outside the
    extraction folder (absolute, a drive, or through ``..``) or one that would unpack far
    beyond its size (a bomb): :class:`LinkConfigError` naming the entry (exit 2)."""
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
    total = 0
    for zi in infos:
        name = zi.filename
        parts = name.replace("\\", "/").split("/")
        if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":") or ".." in parts:
            raise LinkConfigError(f"{where}: '{path}' has the entry {name!r}, outside the folder it "
                                  "is extracted to (absolute or through '..'); refused, nothing extracted")
        total += zi.file_size
        if zi.file_size > RATIO_FLOOR_B and zi.file_size > max_ratio * max(1, zi.compress_size):
            raise LinkConfigError(
                f"{where}: '{path}': entry {name!r} unpacks to {zi.file_size} bytes from "
                f"{zi.compress_size} ({zi.file_size / max(1, zi.compress_size):.0f} x; the bound is "
                f"fmu.max_ratio = {max_ratio:g}): refused as a likely archive bomb, nothing extracted")
    if total > max_mb * 1e6:
        raise LinkConfigError(
            f"{where}: '{path}' unpacks to {total / 1e6:.1f} MB, more than fmu.max_extract_mb = "
            f"{max_mb:g}: refused, nothing extracted")


def fmu_description(fmu_file: Path, md: Any, fmi_version: str) -> dict[str, Any]:
    """The FMU in use as the table header, the JSON and the recording name it: path, model
    name, FMI version, GUID (2.0) or instantiation token (3.0), model identifier, tool."""
    token_key = "guid" if fmi_version == "2.0" else "instantiation_token"
    part = md.coSimulation or md.modelExchange
    return {"path": str(fmu_file), "model_name": md.modelName, "fmi_version": fmi_version,
            token_key: md.guid, "model_identifier": part.modelIdentifier,
            "generation_tool": md.generationTool}


def describe_plant_config(plant_config: Any) -> dict[str, Any]:
    """``{"mapping": ..., "fmu": {...}}`` of the FMU a plant config names, read from its model
    description without loading the binary: what a node started with this plant config
    serves (the CAN and zenoh links report it). Refusals as :func:`inspect_fmu`."""
    from .mapping import resolve_plant_config

    mp = resolve_plant_config(plant_config)
    info = inspect_fmu(mp)
    return {"mapping": mp.source,
            "fmu": fmu_description(info.file, info.model_description, info.fmi_version)}


def check_binary(mp: PlantMapping, info: FmuInfo) -> None:
    """Refuse an FMU without a binary for this platform (naming what it has)."""
    with zipfile.ZipFile(info.file) as zf:
        names = zf.namelist()
    if info.binary not in names:
        have = sorted({n.split("/")[1] for n in names
                       if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1]})
        srcs = " (it carries sources: compile them with fmpy.build.build_platform_binary)" \
            if any(n.startswith("sources/") and n.endswith(".c") for n in names) else ""
        raise LinkConfigError(
            f"{mp.source}: fmu.path: '{info.file}' has no binary for this platform ({info.binary}); "
            f"it has binaries for: {', '.join(have) or 'none'}{srcs}")


def load_slave(mp: PlantMapping, info: FmuInfo, unzipdir: str):
    """Extract the FMU into ``unzipdir`` and load its binary (an fmpy FMU2Slave/FMU3Slave)."""
    import fmpy

    where = f"{mp.source}: fmu.path"
    try:
        fmpy.extract(str(info.file), unzipdir)
    except Exception as exc:
        raise LinkInitializationError(f"{where}: cannot extract '{info.file}': {exc}") from exc
    kwargs = dict(guid=info.model_description.guid, unzipDirectory=unzipdir,
                  modelIdentifier=info.model_identifier,
                  instanceName=mp.instance_name or info.model_identifier)
    cwd = os.getcwd()  # fmpy changes into the binary's folder to load it, and does not
    try:               # change back when the load fails (the folder is then deleted)
        if info.interface == "model-exchange":
            from fmpy.fmi2 import FMU2Model

            return FMU2Model(**kwargs)
        if info.fmi_version == "2.0":
            from fmpy.fmi2 import FMU2Slave

            return FMU2Slave(**kwargs)
        from fmpy.fmi3 import FMU3Slave

        return FMU3Slave(**kwargs)
    except Exception as exc:
        raise LinkConfigError(f"{where}: '{info.file}': cannot load the FMU's binary "
                              f"{info.binary}: {exc}") from exc
    finally:
        if os.getcwd() != cwd:
            os.chdir(cwd)
