"""Plant mapping files: parse and shape-check (names are checked against the FMU later,
in :mod:`.variables`). See ``configs/plants/README.md`` for the format."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from wmr_hil.exceptions import ConfigError, LinkConfigError, LinkInitializationError
from wmr_hil.config.inputs import read_toml
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.resources import config_path
from wmr_hil.control.signals import PLANT_CHANNELS

PLANTS_DIR = config_path("plants")
DEFAULT_PLANT_CONFIG = PLANTS_DIR / "wmr_plant_fmi2.toml"
BUILTIN_PREFIX = "builtin:"
BUILTIN_MODELS = ("wmr_plant",)

COMMAND_SIGNALS = ("tau_left_nm", "tau_right_nm")
#: Model Exchange solvers between ticks: fmpy's CVode and forward Euler, and classical RK4
SOLVERS = ("cvode", "euler", "rk4")
MEASUREMENT_SIGNALS = ("x_m", "y_m", "theta_rad", "v_mps", "omega_radps",
                       "wheel_left_radps", "wheel_right_radps")
SECTION_KEYS = {
    "fmu": ("path", "fmi_version", "communication_step_s", "instance_name", "max_extract_mb",
            "max_ratio", "interface", "solver", "relative_tolerance", "solver_step_s"),
    "commands": COMMAND_SIGNALS,
    "measurements": MEASUREMENT_SIGNALS,
    "plant_channels": PLANT_CHANNELS,
    "parameters": None,  # any FMU parameter name
    "checks": ("motion_probe", "tolerance"),
    "frame": ("origin",),
}


@dataclass(frozen=True, slots=True)
class LinkSettings:
    """Settings of the link itself that a mapping may pass to the FMU (``link.<field>``)."""

    #: largest internal integration step of the plant (FmuLink(rk4_step_s=...))
    rk4_step_s: float = 1e-3


_REF_OBJECTS = {"robot": RobotParams, "initial": InitialState, "link": LinkSettings}


class FmuMappingError(ConfigError, LinkInitializationError):
    """A plant mapping is malformed or does not fit its FMU (``problems`` lists them all)."""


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
    #: [checks]: drive the plant open loop at start and check the mapping against its
    #: motion (probe.py); the kinematic tolerance (relative)
    motion_probe: bool = True
    probe_tolerance: float = 0.02
    #: [fmu] archive bounds (archive.check_archive)
    max_extract_mb: float = 1024.0
    max_ratio: float = 200.0
    #: [fmu] interface ("co-simulation" | "model-exchange"; None: co-simulation if offered)
    #: and, for Model Exchange, the solver between ticks (me.py)
    interface: str | None = None
    solver: str = "cvode"
    relative_tolerance: float = 1e-8
    solver_step_s: float | None = None
    #: [frame] origin: "plant" (the FMU starts where the scenario says: initial.* mapped) or
    #: "scenario" (the FMU starts at its own origin; its pose is carried into the scenario's
    #: frame, rotated by initial.theta_rad and moved to initial.x_m, y_m)
    frame_origin: str = "plant"

    @property
    def builtin(self) -> str | None:
        return self.path[len(BUILTIN_PREFIX):] if self.path.startswith(BUILTIN_PREFIX) else None

    def fmu_file(self) -> Path:
        """The FMU file (``builtin:`` ones are built on first use)."""
        if self.builtin is not None:
            from wmr_hil.seam.fmubuild import ensure_fmu

            return ensure_fmu(self.fmi_version or "2.0")
        expanded = os.path.expandvars(self.path)
        if "$" in expanded:
            raise LinkConfigError(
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


_QUOTING = ("; an FMU variable name is a string: quote it, x_m = { variable = \"body.pos.x\" }; an "
            "FMU parameter with dots in its name is a quoted key: \"body.mass\" = \"robot.mass_kg\"")


def _dotted_keys(key: str, raw: Any) -> list[str]:
    """``a.b = 1`` unquoted is ``a = { b = 1 }`` in TOML: the dotted names meant, if so."""
    if not isinstance(raw, dict) or set(raw) <= {"value", "scale", "offset"}:
        return []
    out = []
    for k, v in raw.items():
        sub = _dotted_keys(k, v)
        out += [f"{key}.{s}" for s in sub] if sub else [f"{key}.{k}"]
    return out


def load_mapping(source: str | Path | Mapping[str, Any]) -> PlantMapping:
    """Read and shape-check a plant mapping (a TOML file, or an already parsed dict)."""
    if isinstance(source, Mapping):
        data, name, base = dict(source), "<plant mapping>", Path.cwd()
    else:
        path = Path(source).expanduser()
        name, base = str(path), path.resolve().parent
        if not path.exists():
            raise FmuMappingError(f"plant_config: mapping file {str(path)!r} not found")
        try:  # a file, readable, not empty, UTF-8, TOML (wmr_hil.config.inputs)
            data = read_toml(path, "plant_config")
        except ConfigError as exc:
            raise FmuMappingError([p + _QUOTING if "not valid TOML" in p else p for p in exc.problems],
                                  source=exc.source) from None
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
        dotted = _dotted_keys(k, raw)
        if dotted:  # an unquoted dotted key: TOML made it a table of tables
            quoted = ", ".join('"' + d + '" = ...' for d in dotted)
            problems.append(
                f"parameters.{k}: a table, not a value; FMU parameter names with dots must be "
                f"quoted keys in TOML: write {quoted}")
            continue
        p = _parse_param(f"parameters.{k}", raw, problems)
        if p is not None:
            params[k] = p
    checks = sections["checks"]
    probe = checks.get("motion_probe", True)
    if not isinstance(probe, bool):
        problems.append(f"checks.motion_probe: must be true or false, got {probe!r}")
    tol = checks.get("tolerance", 0.02)
    if not (_num(tol) and 0 < tol < 1):
        problems.append(f"checks.tolerance: must be a number in (0, 1), got {tol!r}")
    bounds: dict[str, Any] = {}
    for k, allowed in (("interface", ("co-simulation", "model-exchange")), ("solver", SOLVERS)):
        if k in fmu:
            if fmu[k] not in allowed:
                problems.append(f"fmu.{k}: must be one of {', '.join(map(repr, allowed))}, got {fmu[k]!r}")
            else:
                bounds[k] = fmu[k]
    for k in ("max_extract_mb", "max_ratio", "relative_tolerance", "solver_step_s"):
        if k in fmu:
            if not (_num(fmu[k]) and fmu[k] > 0 and (k != "relative_tolerance" or fmu[k] < 1)):
                problems.append(f"fmu.{k}: must be a number > 0{' and < 1' if k == 'relative_tolerance' else ''}, "
                                f"got {fmu[k]!r}")
            else:
                bounds[k] = float(fmu[k])
    origin = sections["frame"].get("origin", "plant")
    if origin not in ("plant", "scenario"):
        problems.append(f"frame.origin: must be \"plant\" or \"scenario\", got {origin!r}")
    posed = sorted(k for k, p in params.items() if p.ref in ("initial.x_m", "initial.y_m", "initial.theta_rad"))
    if origin == "scenario" and posed:
        problems.append(f"frame.origin = \"scenario\": the FMU starts at its own origin, so parameters "
                        f"{', '.join(posed)} must not be set from the initial pose (remove them, or use "
                        f"origin = \"plant\")")
    if problems:
        raise FmuMappingError(problems, source=name)
    return PlantMapping(motion_probe=probe, frame_origin=origin, probe_tolerance=float(tol), **bounds,
                        source=name, path=path, fmi_version=version,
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
