"""Build the project's plant FMUs (FMI 2.0 and 3.0 co-simulation) from ``fmus/wmr_plant``.

The FMUs are compiled with the machine's C compiler (``$CC``, default ``gcc``) against the
FMI headers that FMPy ships (``fmpy/c-code``), and written outside the source tree:
``$WMR_HIL_FMU_DIR/<hash>/`` (default ``~/.cache/wmr-hil/fmus/<hash>/``), where ``<hash>``
covers every input of the build (sources, model descriptions, FMI headers, compiler
flags, this file). A build whose hash matches is reused; two processes that race both
build in private temporary directories and move finished files into place with
``os.replace``, so a reader sees a whole FMU or none.

Each FMU carries its C sources (``sources/``, listed by ``<SourceFiles>`` in an FMI 2.0
``modelDescription.xml`` or by ``sources/buildDescription.xml`` in FMI 3.0), together with
the FMI headers, so other importers can compile it for their platform.

Public API: :func:`build_fmus`, :func:`ensure_fmu`, and, for other source folders laid out
the same way (the tests' third-party plant), :func:`build_fmu` and :func:`cached_fmu`.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from wmr_hil.exceptions import LinkInitializationError
from wmr_hil.resources import fmu_sources_dir

#: the project's own plant FMU sources
SOURCE_DIR = fmu_sources_dir("wmr_plant")
MODEL_NAME = "wmr_plant"
FMI_VERSIONS = ("2.0", "3.0")
#: -ffp-contract=off: no fused multiply-add, so the C arithmetic rounds like Python's
CFLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off", "-Wall")
LIBS = ("-lm",)
#: bump when the layout of the built FMU changes in a way the hash cannot see
BUILD_FORMAT = "1"
STAMP = "build-info.json"


class FmuBuildError(LinkInitializationError):
    """The plant FMU could not be built (no compiler, no FMI headers, compile error)."""


def cache_root() -> Path:
    """Where built FMUs live: ``$WMR_HIL_FMU_DIR``, else ``$XDG_CACHE_HOME/wmr-hil/fmus``."""
    env = os.environ.get("WMR_HIL_FMU_DIR")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "wmr-hil" / "fmus"


def fmi_include_dir() -> Path:
    """The FMI 2.0/3.0 C headers shipped inside the fmpy package (``fmpy/c-code``)."""
    try:
        import fmpy
    except ImportError as exc:  # pragma: no cover - fmpy is a hard dependency
        raise FmuBuildError(f"building the plant FMU needs fmpy for the FMI headers: {exc}") from exc
    inc = Path(fmpy.__file__).resolve().parent / "c-code"
    missing = [h for h in ("fmi2Functions.h", "fmi3Functions.h") if not (inc / h).is_file()]
    if missing:
        raise FmuBuildError(f"fmpy at {inc.parent} ships no FMI headers ({', '.join(missing)} missing in {inc})")
    return inc


def _fmi_headers(fmi_version: str) -> list[Path]:
    prefix = "fmi2" if fmi_version == "2.0" else "fmi3"
    return sorted(fmi_include_dir().glob(prefix + "*.h"))


def _platform_dir(fmi_version: str) -> str:
    import fmpy

    return fmpy.platform if fmi_version == "2.0" else fmpy.platform_tuple


@functools.lru_cache(maxsize=None)
def _compiler() -> tuple[str, str]:
    """(path, version line) of the C compiler."""
    name = os.environ.get("CC", "gcc")
    path = shutil.which(name)
    if path is None:
        raise FmuBuildError(f"CC: C compiler '{name}' not found on PATH; install gcc or set CC")
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, check=False).stdout
    except OSError as exc:
        raise FmuBuildError(f"CC: cannot run '{path}': {exc}") from exc
    return path, (out.splitlines() or ["?"])[0]


def _check_version(fmi_version: str) -> str:
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version: must be one of {', '.join(FMI_VERSIONS)}, got {fmi_version!r}")
    return fmi_version


def _model_description_file(source_dir: Path, fmi_version: str) -> Path:
    tag = "fmi2" if fmi_version == "2.0" else "fmi3"
    for name in (f"modelDescription_{tag}.xml", "modelDescription.xml"):
        if (source_dir / name).is_file():
            return source_dir / name
    raise FmuBuildError(f"{source_dir}: no modelDescription_{tag}.xml (or modelDescription.xml)")


def _recipe(source_dir: Path, fmi_version: str) -> tuple[str, list[str], Path | None]:
    """(model identifier, C sources, build description) as the FMU itself declares them."""
    md_file = _model_description_file(source_dir, fmi_version)
    root = ET.parse(md_file).getroot()
    if root.get("fmiVersion", "").split(".")[0] != fmi_version.split(".")[0]:
        raise FmuBuildError(f"{md_file}: fmiVersion is {root.get('fmiVersion')!r}, expected {fmi_version}")
    cs = root.find("CoSimulation")
    if cs is None:
        raise FmuBuildError(f"{md_file}: no <CoSimulation> element")
    ident = cs.get("modelIdentifier", "")
    bd_file = None
    if fmi_version == "2.0":
        sources = [f.get("name", "") for f in cs.findall("SourceFiles/File")]
    else:
        bd_file = source_dir / "buildDescription.xml"
        if not bd_file.is_file():
            raise FmuBuildError(f"{source_dir}: an FMI 3.0 FMU needs buildDescription.xml listing its sources")
        bd = ET.parse(bd_file).getroot()
        sources = [f.get("name", "") for bc in bd.findall("BuildConfiguration")
                   if bc.get("modelIdentifier") == ident for f in bc.findall("SourceFileSet/SourceFile")]
    if not ident or not sources:
        raise FmuBuildError(f"{md_file}: needs a modelIdentifier and a list of source files")
    for s in sources:
        if not (source_dir / s).is_file():
            raise FmuBuildError(f"{md_file}: declared source file {s!r} not found in {source_dir}")
    return ident, sources, bd_file


def source_hash(source_dir: Path = SOURCE_DIR, fmi_versions: tuple[str, ...] = FMI_VERSIONS) -> str:
    """Hash of every input of a build of ``source_dir`` (16 hex digits)."""
    h = hashlib.sha256()
    h.update(f"format={BUILD_FORMAT};cflags={' '.join(CFLAGS + LIBS)};versions={','.join(fmi_versions)};".encode())
    h.update(_compiler()[1].encode())
    h.update(Path(__file__).read_bytes())
    files = sorted(p for p in Path(source_dir).iterdir() if p.is_file() and p.suffix in {".c", ".h", ".xml"})
    if not files:
        raise FmuBuildError(f"{source_dir}: no FMU sources here")
    for p in files:
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    for v in fmi_versions:
        for p in _fmi_headers(v):
            h.update(p.name.encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:16]


def build_fmu(source_dir: Path, fmi_version: str, out_path: Path) -> Path:
    """Compile ``source_dir`` into one co-simulation FMU at ``out_path`` (atomically).

    ``source_dir`` holds ``modelDescription_fmi2.xml``/``modelDescription_fmi3.xml`` (or
    ``modelDescription.xml``), the C sources they declare, local headers, and for FMI 3.0
    ``buildDescription.xml``.
    """
    source_dir = Path(source_dir)
    _check_version(fmi_version)
    ident, sources, bd_file = _recipe(source_dir, fmi_version)
    cc, _ = _compiler()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".build-", dir=out_path.parent) as tmp:
        root = Path(tmp) / "fmu"
        src = root / "sources"
        bindir = root / "binaries" / _platform_dir(fmi_version)
        src.mkdir(parents=True)
        bindir.mkdir(parents=True)
        shutil.copyfile(_model_description_file(source_dir, fmi_version), root / "modelDescription.xml")
        for name in sources:
            shutil.copyfile(source_dir / name, src / name)
        for h in sorted(source_dir.glob("*.h")):
            shutil.copyfile(h, src / h.name)
        for h in _fmi_headers(fmi_version):  # so the FMU compiles without fmpy
            shutil.copyfile(h, src / h.name)
        if bd_file is not None:
            shutil.copyfile(bd_file, src / "buildDescription.xml")
        for extra in ("README.md", "LICENSE.txt"):
            if (source_dir / extra).is_file():
                (root / "documentation").mkdir(exist_ok=True)
                shutil.copyfile(source_dir / extra, root / "documentation" / extra)
        so = bindir / f"{ident}.so"
        cmd = [cc, *CFLAGS, f"-I{src}", *[str(src / s) for s in sources], "-o", str(so), *LIBS]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise FmuBuildError(
                f"building {ident} (FMI {fmi_version}) from {source_dir} failed:\n  {' '.join(cmd)}\n"
                f"{proc.stderr.strip()}"
            )
        tmp_fmu = Path(tmp) / out_path.name
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_DEFLATED) as zf:
            for p in sorted(root.rglob("*")):
                if p.is_file():
                    zf.write(p, p.relative_to(root).as_posix())
        os.replace(tmp_fmu, out_path)
    return out_path


def _fmu_name(model: str, fmi_version: str) -> str:
    return f"{model}_fmi{fmi_version[0]}.fmu"


def _write_stamp(out_dir: Path, info: dict) -> None:
    fd, tmp = tempfile.mkstemp(prefix=".stamp-", dir=out_dir)
    with os.fdopen(fd, "w") as f:
        json.dump(info, f, indent=1)
    os.replace(tmp, out_dir / STAMP)


def _stamp_matches(out_dir: Path, digest: str, names: list[str]) -> bool:
    try:
        info = json.loads((out_dir / STAMP).read_text())
    except (OSError, ValueError):
        return False
    return info.get("hash") == digest and all((out_dir / n).is_file() for n in names)


def cached_fmu(source_dir: Path, fmi_version: str, force: bool = False) -> Path:
    """Build ``source_dir`` for ``fmi_version`` into the cache (once per source hash)."""
    source_dir = Path(source_dir).resolve()
    _check_version(fmi_version)
    ident, _, _ = _recipe(source_dir, fmi_version)
    digest = source_hash(source_dir, (fmi_version,))
    out_dir = cache_root() / f"{ident}-{digest}"
    name = _fmu_name(ident, fmi_version)
    if force or not _stamp_matches(out_dir, digest, [name]):
        build_fmu(source_dir, fmi_version, out_dir / name)
        _write_stamp(out_dir, {"hash": digest, "source_dir": str(source_dir), "fmus": [name]})
    return out_dir / name


def build_fmus(out_dir: Path | None = None, force: bool = False) -> dict[str, Path]:
    """Build (or reuse) the project's plant FMUs; returns ``{"2.0": path, "3.0": path}``.

    ``out_dir`` defaults to ``cache_root()/<source hash>``. A build there whose stamp
    matches the current source hash is reused unless ``force``.
    """
    digest = source_hash()
    out_dir = Path(out_dir) if out_dir is not None else cache_root() / digest
    paths = {v: out_dir / _fmu_name(MODEL_NAME, v) for v in FMI_VERSIONS}
    if force or not _stamp_matches(out_dir, digest, [p.name for p in paths.values()]):
        for v, p in paths.items():
            build_fmu(SOURCE_DIR, v, p)
        _write_stamp(out_dir, {"hash": digest, "compiler": _compiler()[1], "cflags": list(CFLAGS),
                               "fmus": {v: p.name for v, p in paths.items()}})
    return paths


_ENSURED: dict[str, Path] = {}


def ensure_fmu(fmi_version: str = "2.0") -> Path:
    """Path of the project's plant FMU for ``fmi_version`` ("2.0" or "3.0"), built on first use."""
    _check_version(fmi_version)
    path = _ENSURED.get(fmi_version)
    if path is None or not path.is_file():
        _ENSURED.update(build_fmus())
        path = _ENSURED[fmi_version]
    return path
