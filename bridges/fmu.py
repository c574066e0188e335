"""The ``fmu`` link: any FMI 2.0 / 3.0 co-simulation FMU as a lockstep plant.

A *plant mapping* (TOML) says which FMU variables carry our signals, with units and wheel
naming made explicit (``fmu_value = scale * ours + offset`` for what we send,
``ours = scale * fmu_value + offset`` for what we read)::

    [fmu]
    path = "builtin:wmr_plant"     # or a file path, relative to this mapping file ($VARS expand)
    fmi_version = "2.0"            # optional; checked against the FMU ("builtin:" builds it)
    communication_step_s = 0.001   # optional; exchange(dt) does round(dt/step) doSteps

    [commands]                     # required: tau_left_nm, tau_right_nm (FMU inputs)
    tau_left_nm  = { variable = "tau_left_Nm" }
    tau_right_nm = "tau_right_Nm"  # a bare string is { variable = ..., scale = 1, offset = 0 }

    [measurements]                 # required: x_m, y_m, theta_rad and either v_mps+omega_radps
    x_m = { variable = "x_m" }     # or wheel_left_radps+wheel_right_radps; the missing pair is
    ...                            # derived (v = r(wl+wr)/2, omega = r(wl-wr)/(2R), wl = (v+R omega)/r)

    [plant_channels]               # optional: delta_mass_kg, delta_inertia_kgm2, v_loss_frac,
    v_loss_frac = { variable = "v_loss_frac" }    # omega_loss_frac (FMU inputs)

    [parameters]                   # optional: FMU parameter = number | "robot.<field>" |
    mass_kg = "robot.mass_kg"      # "initial.<field>" | "link.rk4_step_s" |
                                   # { value = ..., scale = ..., offset = ... }

All names are checked against the FMU's model description when the link is made, every
problem reported at once (:class:`FmuMappingError`). Value references are resolved then;
:meth:`FmuLink.exchange` calls the FMU's C functions directly on preallocated ctypes
arrays, so nothing per step is allocated that need not be. See ``configs/plants/README.md``.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import shutil
import tempfile
import tomllib
import zipfile
from collections import deque
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from wmr_hil.exceptions import (
    ConfigError,
    LinkInitializationError,
    LinkOperationError,
    PlantError,
)
from wmr_hil.link import Link
from wmr_hil.params import InitialState, RobotParams
from wmr_hil.resources import config_path
from wmr_hil.signals import PLANT_CHANNELS, Measurement

log = logging.getLogger(__name__)

PLANTS_DIR = config_path("plants")
DEFAULT_PLANT_CONFIG = PLANTS_DIR / "wmr_plant_fmi2.toml"
BUILTIN_PREFIX = "builtin:"
BUILTIN_MODELS = ("wmr_plant",)

COMMAND_SIGNALS = ("tau_left_nm", "tau_right_nm")
MEASUREMENT_SIGNALS = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps",
                       "wheel_left_radps", "wheel_right_radps")
SECTION_KEYS = {
    "fmu": ("path", "fmi_version", "communication_step_s", "instance_name"),
    "commands": COMMAND_SIGNALS,
    "measurements": MEASUREMENT_SIGNALS,
    "plant_channels": PLANT_CHANNELS,
    "parameters": None,  # any FMU parameter name
}


@dataclass(frozen=True, slots=True)
class LinkSettings:
    """Settings of the link itself that a mapping may pass to the FMU (``link.<field>``)."""

    #: largest internal integration step of the plant (FmuLink(rk4_step_s=...))
    rk4_step_s: float = 1e-3


_REF_OBJECTS = {"robot": RobotParams, "initial": InitialState, "link": LinkSettings}
_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]


class FmuMappingError(ConfigError, LinkInitializationError):
    """A plant mapping is malformed or does not fit its FMU (``problems`` lists them all)."""


# ---------------------------------------------------------------------------------------
# mapping file


@dataclass(frozen=True, slots=True)
class Scaled:
    """An FMU variable and the affine map to or from our signal."""

    variable: str
    scale: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, slots=True)
class ParamValue:
    """A start value: a number, or ``scale * <robot|initial>.<field> + offset``."""

    value: float | None = None
    ref: str | None = None
    scale: float = 1.0
    offset: float = 0.0

    def resolve(self, robot: RobotParams, initial: InitialState, settings: "LinkSettings") -> float:
        if self.ref is None:
            return float(self.value)  # type: ignore[arg-type]
        obj, _, attr = self.ref.partition(".")
        base = getattr({"robot": robot, "initial": initial, "link": settings}[obj], attr)
        return self.scale * float(base) + self.offset


@dataclass(frozen=True)
class PlantMapping:
    """A validated plant mapping (shape only; names are checked against the FMU later)."""

    source: str
    path: str
    fmi_version: str | None = None
    communication_step_s: float | None = None
    instance_name: str | None = None
    commands: dict[str, Scaled] = field(default_factory=dict)
    measurements: dict[str, Scaled] = field(default_factory=dict)
    plant_channels: dict[str, Scaled] = field(default_factory=dict)
    parameters: dict[str, ParamValue] = field(default_factory=dict)
    base_dir: Path = field(default=Path("."))

    @property
    def builtin(self) -> str | None:
        return self.path[len(BUILTIN_PREFIX):] if self.path.startswith(BUILTIN_PREFIX) else None

    def fmu_file(self) -> Path:
        """The FMU file (``builtin:`` ones are built on first use)."""
        if self.builtin is not None:
            from wmr_hil.fmubuild import ensure_fmu

            return ensure_fmu(self.fmi_version or "2.0")
        expanded = os.path.expandvars(self.path)
        if "$" in expanded:
            raise LinkInitializationError(
                f"{self.source}: fmu.path: {self.path!r} names an environment variable that is not set")
        p = Path(expanded).expanduser()
        return p if p.is_absolute() else (self.base_dir / p)


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _parse_scaled(where: str, raw: Any, problems: list[str]) -> Scaled | None:
    if isinstance(raw, str):
        raw = {"variable": raw}
    if not isinstance(raw, dict):
        problems.append(f"{where}: expected a table {{ variable = \"...\", scale = 1.0, offset = 0.0 }} "
                        f"or a variable name, got {raw!r}")
        return None
    ok = True
    for k in raw:
        if k not in ("variable", "scale", "offset"):
            problems.append(f"{where}.{k}: unknown key; expected variable, scale, offset")
            ok = False
    var = raw.get("variable")
    if not isinstance(var, str) or not var:
        problems.append(f"{where}.variable: must be an FMU variable name, got {var!r}")
        ok = False
    scale, offset = raw.get("scale", 1.0), raw.get("offset", 0.0)
    if not _num(scale) or not math.isfinite(scale) or scale == 0:
        problems.append(f"{where}.scale: must be a finite non-zero number, got {scale!r}")
        ok = False
    if not _num(offset) or not math.isfinite(offset):
        problems.append(f"{where}.offset: must be a finite number, got {offset!r}")
        ok = False
    return Scaled(var, float(scale), float(offset)) if ok else None


def _parse_ref(where: str, ref: str, problems: list[str]) -> bool:
    obj, dot, attr = ref.partition(".")
    cls = _REF_OBJECTS.get(obj)
    names = [f.name for f in fields(cls)] if cls else []
    if not dot or cls is None or attr not in names:
        valid = ", ".join(f"{o}.{f.name}" for o, c in _REF_OBJECTS.items() for f in fields(c))
        problems.append(f"{where}: unknown reference {ref!r}; expected a number or one of: {valid}")
        return False
    return True


def _parse_param(where: str, raw: Any, problems: list[str]) -> ParamValue | None:
    if _num(raw):
        return ParamValue(value=float(raw))
    if isinstance(raw, str):
        return ParamValue(ref=raw) if _parse_ref(where, raw, problems) else None
    if isinstance(raw, dict):
        bad = [k for k in raw if k not in ("value", "scale", "offset")]
        for k in bad:
            problems.append(f"{where}.{k}: unknown key; expected value, scale, offset")
        value, scale, offset = raw.get("value"), raw.get("scale", 1.0), raw.get("offset", 0.0)
        ok = not bad
        if not (_num(scale) and _num(offset)):
            problems.append(f"{where}: scale and offset must be numbers, got {scale!r}, {offset!r}")
            ok = False
        if _num(value):
            return ParamValue(value=scale * float(value) + offset) if ok else None
        if isinstance(value, str) and _parse_ref(f"{where}.value", value, problems) and ok:
            return ParamValue(ref=value, scale=float(scale), offset=float(offset))
        if not isinstance(value, str):
            problems.append(f"{where}.value: expected a number or \"robot.<field>\"/\"initial.<field>\", "
                            f"got {value!r}")
        return None
    problems.append(f"{where}: expected a number, \"robot.<field>\", \"initial.<field>\" or a table, got {raw!r}")
    return None


def load_mapping(source: str | Path | Mapping[str, Any]) -> PlantMapping:
    """Read and shape-check a plant mapping (a TOML file, or an already parsed dict)."""
    if isinstance(source, Mapping):
        data, name, base = dict(source), "<plant mapping>", Path.cwd()
    else:
        path = Path(source).expanduser()
        name, base = str(path), path.resolve().parent
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise FmuMappingError(f"plant_config: mapping file {str(path)!r} not found") from None
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise FmuMappingError(f"not a readable TOML file: {exc}", source=name) from exc
    problems: list[str] = []
    for key in data:
        if key not in SECTION_KEYS:
            problems.append(f"{key}: unknown section; expected: {', '.join(SECTION_KEYS)}")
    sections: dict[str, dict] = {}
    for sec, allowed in SECTION_KEYS.items():
        raw = data.get(sec, {})
        if not isinstance(raw, dict):
            problems.append(f"{sec}: must be a table, got {raw!r}")
            raw = {}
        if allowed is not None:
            for k in raw:
                if k not in allowed:
                    problems.append(f"{sec}.{k}: unknown key; expected one of: {', '.join(allowed)}")
        sections[sec] = raw

    fmu = sections["fmu"]
    path = fmu.get("path")
    if not isinstance(path, str) or not path:
        problems.append(f"fmu.path: required, a file path or \"builtin:wmr_plant\", got {path!r}")
        path = ""
    elif path.startswith(BUILTIN_PREFIX) and path[len(BUILTIN_PREFIX):] not in BUILTIN_MODELS:
        problems.append(f"fmu.path: unknown built-in FMU {path!r}; built-in: "
                        + ", ".join(BUILTIN_PREFIX + m for m in BUILTIN_MODELS))
    version = fmu.get("fmi_version")
    if version is not None and version not in ("2.0", "3.0"):
        problems.append(f"fmu.fmi_version: must be \"2.0\" or \"3.0\", got {version!r}")
    step = fmu.get("communication_step_s")
    if step is not None and not (_num(step) and math.isfinite(step) and step > 0):
        problems.append(f"fmu.communication_step_s: must be a number > 0, got {step!r}")
    inst = fmu.get("instance_name")
    if inst is not None and not isinstance(inst, str):
        problems.append(f"fmu.instance_name: must be a string, got {inst!r}")

    def scaled_section(sec: str) -> dict[str, Scaled]:
        out = {}
        for k, raw in sections[sec].items():
            if SECTION_KEYS[sec] is not None and k not in SECTION_KEYS[sec]:  # type: ignore[operator]
                continue
            s = _parse_scaled(f"{sec}.{k}", raw, problems)
            if s is not None:
                out[k] = s
        return out

    commands = scaled_section("commands")
    measurements = scaled_section("measurements")
    channels = scaled_section("plant_channels")
    for k in COMMAND_SIGNALS:
        if k not in sections["commands"]:
            problems.append(f"commands.{k}: required (the FMU input that takes it)")
    for k in ("x_m", "y_m", "theta_rad"):
        if k not in sections["measurements"]:
            problems.append(f"measurements.{k}: required (the FMU output that gives it)")
    m = sections["measurements"]
    has_vw = "v_mps" in m and "omega_radps" in m
    has_wheels = "wheel_left_radps" in m and "wheel_right_radps" in m
    if not (has_vw or has_wheels):
        problems.append("measurements: map v_mps and omega_radps, or wheel_left_radps and "
                        "wheel_right_radps (the other pair is derived)")
    params = {}
    for k, raw in sections["parameters"].items():
        p = _parse_param(f"parameters.{k}", raw, problems)
        if p is not None:
            params[k] = p
    if problems:
        raise FmuMappingError(problems, source=name)
    return PlantMapping(source=name, path=path, fmi_version=version,
                        communication_step_s=float(step) if step is not None else None,
                        instance_name=inst, commands=commands, measurements=measurements,
                        plant_channels=channels, parameters=params, base_dir=base)


def resolve_plant_config(plant_config: str | Path | Mapping[str, Any] | None) -> PlantMapping:
    """None -> our FMU (FMI 2.0); a path; or a name under ``configs/plants`` (``wmr_plant_fmi3``)."""
    if plant_config is None:
        return load_mapping(DEFAULT_PLANT_CONFIG)
    if isinstance(plant_config, Mapping):
        return load_mapping(plant_config)
    p = Path(plant_config).expanduser()
    if not p.exists() and not p.suffix and (PLANTS_DIR / f"{p.name}.toml").is_file() and p.name == str(plant_config):
        p = PLANTS_DIR / f"{p.name}.toml"
    return load_mapping(p)


# ---------------------------------------------------------------------------------------
# FMI 2 logging: fmpy's variadic-logger proxy keeps ONE Python logger per process, so all
# our FMI 2 instances share one dispatcher that routes by componentEnvironment.

_LOG_SINKS: dict[int, "FmuLink"] = {}
_fmi2_dispatch_cb = None


def _fmi2_dispatch(env, instance_name, status, category, message):  # pragma: no cover - C callback
    link = _LOG_SINKS.get(env or 0)
    if link is not None:
        link._on_log(status, category, message)
    else:  # someone else's FMU (fmpy's default callbacks): behave like fmpy does
        from fmpy.fmi2 import printLogMessage

        printLogMessage(env, instance_name, status, category, message)


def _fmi2_callbacks(token: int):
    global _fmi2_dispatch_cb
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    if _fmi2_dispatch_cb is None:
        _fmi2_dispatch_cb = fmi2CallbackLoggerTYPE(_fmi2_dispatch)
    cb = fmi2CallbackFunctions()
    cb.logger = _fmi2_dispatch_cb
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = token
    addLoggerProxy(ctypes.byref(cb))  # (re)points the proxy at our dispatcher
    return cb


# ---------------------------------------------------------------------------------------
# the link


def _status_name(status: int) -> str:
    return _STATUS[status] if 0 <= status < len(_STATUS) else f"illegal status {status}"


class FmuLink(Link):
    """A co-simulation FMU stepped in lockstep; see the module docstring for the mapping."""

    name = "fmu"
    time_mode = "lockstep"

    def __init__(self, robot: RobotParams | None = None, initial: InitialState | None = None,
                 plant_config: str | Path | Mapping[str, Any] | None = None,
                 rk4_step_s: float = 1e-3, **_ignored: object):
        self.robot = robot if robot is not None else RobotParams()
        self.initial = initial if initial is not None else InitialState()
        self.settings = LinkSettings(rk4_step_s=rk4_step_s)
        self._slave = None
        self._unzipdir: str | None = None
        self._component = None
        self._running = False
        self._failed = False
        self._messages: deque[str] = deque(maxlen=32)
        self._t = 0.0
        self._pending: dict[str, float] = {}
        self.mapping = resolve_plant_config(plant_config)
        try:
            self._open()
        except BaseException:
            self._release()
            raise

    # -- set-up ---------------------------------------------------------------------------

    def _open(self) -> None:
        import fmpy
        from fmpy import read_model_description

        mp = self.mapping
        where = f"{mp.source}: fmu.path"
        fmu_file = Path(mp.fmu_file())
        self.fmu_file = fmu_file
        if not fmu_file.is_file():
            raise LinkInitializationError(f"{where}: FMU file '{fmu_file}' not found")
        if not zipfile.is_zipfile(fmu_file):
            raise LinkInitializationError(f"{where}: '{fmu_file}' is not an FMU (not a ZIP archive)")
        try:
            md = read_model_description(str(fmu_file), validate=False)
        except Exception as exc:
            raise LinkInitializationError(
                f"{where}: '{fmu_file}' is corrupt: cannot read modelDescription.xml: {exc}") from exc
        self.model_description = md
        version = md.fmiVersion or "?"
        major = version.split(".")[0]
        if major not in ("2", "3"):
            raise LinkInitializationError(f"{where}: '{fmu_file}' is FMI {version}; FmuLink supports FMI 2.0 and 3.0")
        if mp.fmi_version is not None and mp.fmi_version.split(".")[0] != major:
            raise LinkInitializationError(
                f"{mp.source}: fmu.fmi_version: mapping says {mp.fmi_version!r} but '{fmu_file}' is FMI {version}")
        self.fmi_version = "2.0" if major == "2" else "3.0"
        if md.coSimulation is None:
            raise LinkInitializationError(
                f"{where}: '{fmu_file}' ({md.modelName}) is a Model Exchange FMU only; "
                f"FmuLink needs a Co-Simulation FMU")
        ident = md.coSimulation.modelIdentifier
        plat = fmpy.platform if major == "2" else fmpy.platform_tuple
        binary = f"binaries/{plat}/{ident}{fmpy.sharedLibraryExtension}"
        with zipfile.ZipFile(fmu_file) as zf:
            names = zf.namelist()
        if binary not in names:
            have = sorted({n.split("/")[1] for n in names
                           if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1]})
            srcs = " (it carries sources: compile them with fmpy.build.build_platform_binary)" \
                if any(n.startswith("sources/") and n.endswith(".c") for n in names) else ""
            raise LinkInitializationError(
                f"{where}: '{fmu_file}' has no binary for this platform ({binary}); "
                f"it has binaries for: {', '.join(have) or 'none'}{srcs}")
        self._resolve(md)
        # extract and load the shared library
        self._unzipdir = tempfile.mkdtemp(prefix="wmr-hil-fmu-")
        try:
            fmpy.extract(str(fmu_file), self._unzipdir)
        except Exception as exc:
            raise LinkInitializationError(f"{where}: cannot extract '{fmu_file}': {exc}") from exc
        kwargs = dict(guid=md.guid, unzipDirectory=self._unzipdir, modelIdentifier=ident,
                      instanceName=mp.instance_name or ident)
        try:
            if major == "2":
                from fmpy.fmi2 import FMU2Slave

                self._slave = FMU2Slave(**kwargs)
            else:
                from fmpy.fmi3 import FMU3Slave

                self._slave = FMU3Slave(**kwargs)
        except Exception as exc:
            raise LinkInitializationError(f"{where}: cannot load the FMU's binary {binary}: {exc}") from exc
        self._bind_functions()

    def _resolve(self, md) -> None:
        """Check every mapped name against the model description; build vr arrays."""
        mp = self.mapping
        real_types = ("Real", "Float64")
        by_name = {v.name: v for v in md.modelVariables}

        def names_of(causality: str) -> str:
            found = [v.name for v in md.modelVariables if v.causality == causality]
            return ", ".join(found) or "none"

        problems: list[str] = []

        def lookup(where: str, var: str, causality: str, what: str):
            v = by_name.get(var)
            if v is None:
                problems.append(f"{where}: FMU has no {what} '{var}'; {what}s are: {names_of(causality)}")
                return None
            if v.causality != causality:
                problems.append(f"{where}: FMU variable '{var}' is a{'n' if v.causality[0] in 'aeio' else ''} "
                                f"{v.causality}, not a{'n' if what[0] in 'aeio' else ''} {what}; "
                                f"{what}s are: {names_of(causality)}")
                return None
            if v.type not in real_types:
                problems.append(f"{where}: FMU {what} '{var}' is of type {v.type}; only Real/Float64 are supported")
                return None
            return v

        cmd = {k: lookup(f"commands.{k}", s.variable, "input", "input") for k, s in mp.commands.items()}
        meas = {k: lookup(f"measurements.{k}", s.variable, "output", "output") for k, s in mp.measurements.items()}
        chan = {k: lookup(f"plant_channels.{k}", s.variable, "input", "input") for k, s in mp.plant_channels.items()}
        par = {k: lookup(f"parameters.{k}", k, "parameter", "parameter") for k in mp.parameters}
        if problems:
            raise FmuMappingError(problems, source=mp.source)
        vr_t = ctypes.c_uint
        # commands: u = scale*ours + offset
        cl, cr = mp.commands["tau_left_nm"], mp.commands["tau_right_nm"]
        self._u_vr = (vr_t * 2)(cmd["tau_left_nm"].valueReference, cmd["tau_right_nm"].valueReference)
        self._u_buf = (ctypes.c_double * 2)()
        # torques and plant channels in one array: a changed channel rides with the next
        # exchange's single set call instead of costing a call of its own
        chan_names = list(mp.plant_channels)
        self._nx = 2 + len(chan_names)
        self._x_vr = (vr_t * self._nx)(cmd["tau_left_nm"].valueReference, cmd["tau_right_nm"].valueReference,
                                       *(chan[k].valueReference for k in chan_names))
        self._x_buf = (ctypes.c_double * self._nx)()
        self._x_idx = {k: 2 + i for i, k in enumerate(chan_names)}
        self._dirty = False
        self._ucoef = (cl.scale, cl.offset, cr.scale, cr.offset)
        # measurements: unique output vrs, then per-signal (index, scale, offset)
        vrs: list[int] = []
        idx: dict[str, int] = {}
        for k in MEASUREMENT_SIGNALS:
            if k in meas:
                vr = meas[k].valueReference
                if vr not in vrs:
                    vrs.append(vr)
                idx[k] = vrs.index(vr)
        self._y_vr = (vr_t * len(vrs))(*vrs)
        self._y_buf = (ctypes.c_double * len(vrs))()
        self._ny = len(vrs)

        def coef(k):
            s = mp.measurements.get(k)
            return (idx[k], s.scale, s.offset) if s is not None else (0, 0.0, 0.0)

        self._derive_vw = not ("v_mps" in idx and "omega_radps" in idx)
        self._derive_wheels = not ("wheel_left_radps" in idx and "wheel_right_radps" in idx)
        self._ycoef = tuple(c for k in MEASUREMENT_SIGNALS for c in coef(k))
        # the FMU's outputs are our measurement, in our order and units (our own FMU):
        # no per-step arithmetic at all
        self._identity = (not self._derive_vw and not self._derive_wheels
                          and self._ycoef == tuple(c for i in range(7) for c in (i, 1.0, 0.0)))
        self._out_names = {k: mp.measurements[k].variable for k in idx}
        # plant channels
        self._chan = {}
        for k, s in mp.plant_channels.items():
            self._chan[k] = ((vr_t * 1)(chan[k].valueReference), (ctypes.c_double * 1)(), s.scale, s.offset)
        self.plant_channels = frozenset(self._chan)
        self._params = [(k, par[k].valueReference) for k in mp.parameters]
        self._names = {v.valueReference: v.name for v in md.modelVariables}

    def _bind_functions(self) -> None:
        """Private ctypes prototypes for the hot path (fmpy's wrappers allocate per call)."""
        dll = self._slave.dll
        u32p, dblp, boolp = ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_bool)
        vp, sz, dbl = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double
        if self.fmi_version == "2.0":
            names = ("fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
            sig = ([vp, u32p, sz, dblp], [vp, u32p, sz, dblp], [vp, dbl, dbl, ctypes.c_int])
        else:
            names = ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep")
            sig = ([vp, u32p, sz, dblp, sz], [vp, u32p, sz, dblp, sz],
                   [vp, dbl, dbl, ctypes.c_bool, boolp, boolp, boolp, dblp])
        fns = []
        for n, argtypes in zip(names, sig):
            f = dll[n]  # a new function object: fmpy's own keeps its prototype
            f.argtypes = argtypes
            f.restype = ctypes.c_int
            fns.append(f)
        self._set_fn, self._get_fn, self._step_fn = fns
        self._fn_names = names
        self._ev = ctypes.c_bool()
        self._term = ctypes.c_bool()
        self._early = ctypes.c_bool()
        self._last_t = ctypes.c_double()
        self._step_extra = (ctypes.pointer(self._ev), ctypes.pointer(self._term),
                            ctypes.pointer(self._early), ctypes.pointer(self._last_t))

    # -- logging --------------------------------------------------------------------------

    def _on_log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        self._messages.append(text)
        log.log(logging.ERROR if status >= 3 else logging.WARNING if status >= 1 else logging.DEBUG,
                "FMU %s [%s] %s", self.fmu_file.name, _status_name(status), text)

    def _on_log3(self, env, status, category, message) -> None:  # pragma: no cover - C callback
        self._on_log(status, category, message)

    def _fmu_says(self) -> str:
        if not self._messages:
            return ""
        return ": FMU says: " + " | ".join(self._messages)

    def _call_error(self, fn: str, status: int, t_s: float | None, exc_type=PlantError, what: str = ""):
        from fmpy.fmi1 import FMICallException

        self._failed = status >= 3
        cause = FMICallException(function=fn, status=status)
        msg = f"FMU '{self.fmu_file.name}': {fn}{what} failed with status {status} ({_status_name(status)})" \
              + self._fmu_says()
        self._messages.clear()
        if issubclass(exc_type, LinkOperationError):
            return exc_type(msg, t_s=t_s), cause
        return exc_type(msg), cause

    # -- Link API -------------------------------------------------------------------------

    def start(self) -> Measurement:
        """Instantiate (or reset), write parameters, initialize; return the first measurement."""
        if self._is_shutdown:
            raise LinkOperationError("fmu link: start() after shutdown()")
        s = self._slave
        self._messages.clear()
        try:
            if self._component is None:
                if self.fmi_version == "2.0":
                    self._token = id(self)
                    _LOG_SINKS[self._token] = self
                    self._callbacks = _fmi2_callbacks(self._token)
                    s.instantiate(callbacks=self._callbacks)
                else:
                    s.instantiate(logMessage=self._on_log3)
                self._component = s.component
            else:
                s.reset()
        except Exception as exc:
            raise LinkInitializationError(
                f"{self.mapping.source}: cannot instantiate FMU '{self.fmu_file.name}': {exc}{self._fmu_says()}"
            ) from exc
        self._running = False
        self._failed = False
        self._t = 0.0
        self._dt_plan = (None, 1, 0.0)
        try:
            values = [(vr, self.mapping.parameters[k].resolve(self.robot, self.initial, self.settings), k)
                      for k, vr in self._params]
            for vr, value, k in values:
                self._set_scalar(vr, value, f"parameters.{k}", LinkInitializationError)
            if self.fmi_version == "2.0":
                s.setupExperiment(startTime=0.0)
                s.enterInitializationMode()
            else:
                s.enterInitializationMode(startTime=0.0)
            # zero torque and the held plant channels, before the first step
            ub = self._u_buf
            a, b, c, d = self._ucoef
            ub[0], ub[1] = b, d
            self._set_inputs("commands")
            for ch, v in self._pending.items():
                self._set_channel(ch, v)
                _, _, scale, offset = self._chan[ch]
                self._x_buf[self._x_idx[ch]] = scale * v + offset
            self._dirty = False
            s.exitInitializationMode()
        except (LinkInitializationError, PlantError):
            raise
        except Exception as exc:
            raise LinkInitializationError(
                f"{self.mapping.source}: initializing FMU '{self.fmu_file.name}' failed: {exc}{self._fmu_says()}"
            ) from exc
        self._running = True
        m = self._read(0.0)
        self._check_initial(m)
        return m

    def _check_initial(self, m: Measurement) -> None:
        """Refuse to run from a pose the FMU was not given (an unmapped initial.* field)."""
        ini = self.initial
        for k in ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps"):
            want, got = getattr(ini, k), getattr(m, k)
            err = abs(got - want)
            if k == "theta_rad":
                err = abs(math.remainder(got - want, 2 * math.pi))
            if err > 1e-9 * (1.0 + abs(want)):
                raise LinkInitializationError(
                    f"{self.mapping.source}: initial.{k} = {want!r} but FMU '{self.fmu_file.name}' starts at "
                    f"{k} = {got!r}; map the FMU parameter that sets it to \"initial.{k}\" in [parameters]")

    def _set_scalar(self, vr: int, value: float, where: str, exc_type) -> None:
        arr_vr = (ctypes.c_uint * 1)(vr)
        arr = (ctypes.c_double * 1)(value)
        st = self._set_fn(self._component, arr_vr, 1, arr) if self.fmi_version == "2.0" \
            else self._set_fn(self._component, arr_vr, 1, arr, 1)
        if st > 1:
            err, cause = self._call_error(self._fn_names[0], st, self._t, exc_type,
                                          f" ({where}: {self._names.get(vr, vr)} = {value!r})")
            raise err from cause

    def _set_inputs(self, what: str) -> None:
        st = self._set_fn(self._component, self._u_vr, 2, self._u_buf) if self.fmi_version == "2.0" \
            else self._set_fn(self._component, self._u_vr, 2, self._u_buf, 2)
        if st > 1:
            err, cause = self._call_error(self._fn_names[0], st, self._t, PlantError, f" ({what})")
            raise err from cause

    def _set_channel(self, channel: str, value: float) -> None:
        vr_arr, buf, scale, offset = self._chan[channel]
        buf[0] = scale * value + offset
        st = self._set_fn(self._component, vr_arr, 1, buf) if self.fmi_version == "2.0" \
            else self._set_fn(self._component, vr_arr, 1, buf, 1)
        if st > 1:
            err, cause = self._call_error(self._fn_names[0], st, self._t, PlantError,
                                          f" (plant_channels.{channel} = {value!r})")
            raise err from cause

    def set_plant_input(self, channel: str, value: float) -> None:
        if channel not in self._chan:
            super().set_plant_input(channel, value)  # raises UnsupportedChannelError
        value = float(value)
        self._pending[channel] = value
        if self._running:
            if not math.isfinite(value):
                self._set_channel(channel, value)  # the FMU refuses it, with its own message
            _, _, scale, offset = self._chan[channel]
            self._x_buf[self._x_idx[channel]] = scale * value + offset
            self._dirty = True

    def plant_input_setter(self, channel: str):
        if channel not in self._chan:
            super().set_plant_input(channel, 0.0)  # raises UnsupportedChannelError
        _, _, scale, offset = self._chan[channel]
        buf, i, pending, isfinite = self._x_buf, self._x_idx[channel], self._pending, math.isfinite

        def setter(value: float) -> None:
            if not self._running or not isfinite(value):
                self.set_plant_input(channel, value)
                return
            pending[channel] = value
            buf[i] = scale * value + offset
            self._dirty = True
        return setter

    def _plan(self, dt_s: float) -> tuple[Any, int, float]:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise LinkOperationError(f"fmu link: dt_s must be finite and > 0, got {dt_s!r}", t_s=self._t)
        step = self.mapping.communication_step_s
        if step is None:
            plan = (dt_s, 1, dt_s)
        else:
            k = round(dt_s / step)
            if k < 1 or abs(k * step - dt_s) > 1e-9 * dt_s:
                raise LinkOperationError(
                    f"fmu link: dt_s = {dt_s!r} is not a whole multiple of fmu.communication_step_s = "
                    f"{step!r} ({self.mapping.source})", t_s=self._t)
            plan = (dt_s, k, step)
        self._dt_plan = plan
        return plan

    def exchange(self, tau_left_nm: float, tau_right_nm: float, dt_s: float) -> Measurement:
        if not self._running:
            raise LinkOperationError("fmu link: exchange() before start() or after a failure", t_s=self._t)
        a, b, c, d = self._ucoef
        ub = self._u_buf
        ub[0] = a * tau_left_nm + b
        ub[1] = c * tau_right_nm + d
        comp = self._component
        t = self._t
        if self._dirty:  # channels changed since the last exchange: send all inputs at once
            self._dirty = False
            xb, nx = self._x_buf, self._nx
            xb[0], xb[1] = ub[0], ub[1]
            if self.fmi_version == "2.0":
                st = self._set_fn(comp, self._x_vr, nx, xb)
            else:
                st = self._set_fn(comp, self._x_vr, nx, xb, nx)
        elif self.fmi_version == "2.0":
            st = self._set_fn(comp, self._u_vr, 2, ub)
        else:
            st = self._set_fn(comp, self._u_vr, 2, ub, 2)
        if st > 1:
            self._running = not (st >= 3)
            err, cause = self._call_error(self._fn_names[0], st, t, PlantError,
                                          f" (tau_left_nm = {tau_left_nm!r}, tau_right_nm = {tau_right_nm!r})")
            raise err from cause
        plan = self._dt_plan
        if plan[0] != dt_s:
            plan = self._plan(dt_s)
        n, h = plan[1], plan[2]
        step = self._step_fn
        if self.fmi_version == "2.0":
            if n == 1:
                st = step(comp, t, h, 1)
            else:
                for i in range(n):
                    st = step(comp, t + i * h, h, 1)
                    if st > 1:
                        t = t + i * h
                        break
        else:
            e1, e2, e3, e4 = self._step_extra
            for i in range(n):
                st = step(comp, t + i * h, h, True, e1, e2, e3, e4)
                if st > 1 or self._term.value:
                    t = t + i * h
                    break
        if st > 1:
            self._running = False
            err, cause = self._call_error(self._fn_names[2], st, t, PlantError)
            raise err from cause
        if self.fmi_version != "2.0" and self._term.value:
            self._running = False
            raise PlantError(f"FMU '{self.fmu_file.name}': fmi3DoStep asked to terminate the simulation"
                             + self._fmu_says(), t_s=t)
        self._t = t = self._t + dt_s
        return self._read(t)

    def _read(self, t: float) -> Measurement:
        if self.fmi_version == "2.0":
            st = self._get_fn(self._component, self._y_vr, self._ny, self._y_buf)
        else:
            st = self._get_fn(self._component, self._y_vr, self._ny, self._y_buf, self._ny)
        if st > 1:
            self._running = False
            err, cause = self._call_error(self._fn_names[1], st, t, PlantError)
            raise err from cause
        if self._identity:
            m = Measurement(t, *self._y_buf)
            if not math.isfinite(m[1] + m[2] + m[3] + m[4] + m[5] + m[6] + m[7]):
                self._non_finite(t, m._asdict())
            return m
        y = self._y_buf[:]
        (ix, sx, ox, iy, sy, oy, it, st_, ot, iv, sv, ov, iw, sw, ow,
         il, sl, ol, ir, sr, or_) = self._ycoef
        x = sx * y[ix] + ox
        yy = sy * y[iy] + oy
        th = st_ * y[it] + ot
        if self._derive_vw:
            wl = sl * y[il] + ol
            wr = sr * y[ir] + or_
            r, R = self.robot.wheel_radius_m, self.robot.half_track_m
            v = r * (wl + wr) / 2.0
            w = r * (wl - wr) / (2.0 * R)
        else:
            v = sv * y[iv] + ov
            w = sw * y[iw] + ow
            if self._derive_wheels:
                r, R = self.robot.wheel_radius_m, self.robot.half_track_m
                wl = (v + R * w) / r
                wr = (v - R * w) / r
            else:
                wl = sl * y[il] + ol
                wr = sr * y[ir] + or_
        if not math.isfinite(x + yy + th + v + w + wl + wr):
            self._non_finite(t, dict(x_m=x, y_m=yy, theta_rad=th, v_mps=v, omega_radps=w,
                                     wheel_left_radps=wl, wheel_right_radps=wr))
        return Measurement(t, x, yy, th, v, w, wl, wr)

    def _non_finite(self, t: float, values: dict[str, float]) -> None:
        bad = [k for k, v in values.items() if not math.isfinite(v)]
        if not bad:  # the finite values only overflowed when summed
            return
        self._running = False
        desc = ", ".join(f"{k} = {values[k]!r}" + (f" (from FMU output '{self._out_names[k]}')"
                                                    if k in self._out_names else " (derived)") for k in bad)
        raise PlantError(f"FMU '{self.fmu_file.name}' returned a non-finite measurement: {desc}"
                         + self._fmu_says(), t_s=t)

    def command_zero(self) -> None:
        """Zero torque (the FMU inputs' zero-torque values); a no-op when not running."""
        if self._component is None or self._failed or not self._running:
            return
        a, b, c, d = self._ucoef
        self._u_buf[0], self._u_buf[1] = b, d
        try:
            self._set_inputs("command_zero")
        except PlantError as exc:  # the safe state is best effort at shutdown
            log.warning("%s", exc)

    def _shutdown(self) -> None:
        self._release()

    def _release(self) -> None:
        s, self._slave = self._slave, None
        self._set_fn = self._get_fn = self._step_fn = None
        if s is not None:
            try:
                if self._component is not None:
                    if self._running and not self._failed:
                        try:
                            s.terminate()
                        except Exception as exc:  # still free the instance
                            log.warning("FMU %s: terminate failed: %s", self.fmu_file.name, exc)
                    s.freeInstance()  # frees the instance and unloads the library
                else:
                    s.freeLibrary()
            finally:
                self._component = None
                self._running = False
                _LOG_SINKS.pop(getattr(self, "_token", -1), None)
        if self._unzipdir is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    @property
    def t_s(self) -> float:
        """Simulation time of the last measurement."""
        return self._t

    def __repr__(self) -> str:
        return f"FmuLink({getattr(self, 'fmu_file', '?')!s}, fmi {getattr(self, 'fmi_version', '?')})"
