"""A plant mapping checked against its FMU's model description: every mapped name exists
with the right causality, variability and type (all problems reported at once), and,
for ``wmr-hil validate``, the mapping's scales against the units the FMU declares."""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any

from .mapping import FmuMappingError, PlantMapping

REAL_TYPES = ("Real", "Float64")
#: what each role accepts (FMI 2.0 / 3.0 variability)
VARIABILITY = {"input": ("continuous", "discrete"), "output": ("continuous", "discrete"),
               "parameter": ("fixed", "tunable")}


@dataclass(frozen=True)
class MappedVariables:
    """Our signal -> the FMU's ModelVariable, per mapping section."""

    commands: dict[str, Any]
    measurements: dict[str, Any]
    plant_channels: dict[str, Any]
    parameters: dict[str, Any]


def _a(word: str) -> str:
    return f"a{'n' if word[0] in 'aeio' else ''} {word}"


def lookup_variables(mp: PlantMapping, md) -> MappedVariables:
    """Check every mapped name against the model description ``md`` (fmpy's)."""
    by_name = {v.name: v for v in md.modelVariables}

    def names_of(causality: str) -> list[str]:
        return [v.name for v in md.modelVariables if v.causality == causality]

    problems: list[str] = []

    def lookup(where: str, var: str, causality: str, what: str):
        v = by_name.get(var)
        if v is None:
            names = names_of(causality)
            low = {n.lower(): n for n in names}
            near = [low[var.lower()]] if var.lower() in low else []
            near += [low[n] for n in difflib.get_close_matches(var.lower(), list(low), n=3, cutoff=0.6)
                     if low[n] not in near]
            hint = f" (did you mean {', '.join(repr(n) for n in near[:3])}?)" if near else ""
            problems.append(f"{where}: FMU has no {what} '{var}'{hint}; {what}s are: "
                            f"{', '.join(names_of(causality)) or 'none'}")
            return None
        if v.causality != causality:
            problems.append(f"{where}: FMU variable '{var}' is {_a(v.causality)}, not {_a(what)}; "
                            f"{what}s are: {', '.join(names_of(causality)) or 'none'}")
            return None
        if v.type not in REAL_TYPES:
            problems.append(f"{where}: FMU {what} '{var}' is of type {v.type}; only Real/Float64 are supported")
            return None
        if getattr(v, "dimensions", None):
            problems.append(f"{where}: FMU {what} '{var}' is an array; only scalars can be mapped")
            return None
        ok = VARIABILITY[causality]
        if v.variability is not None and v.variability not in ok:
            problems.append(f"{where}: FMU {what} '{var}' has variability '{v.variability}'; "
                            f"{_a(what)} must be {' or '.join(ok)}")
            return None
        return v

    cmd = {k: lookup(f"commands.{k}", s.variable, "input", "input") for k, s in mp.commands.items()}
    meas = {k: lookup(f"measurements.{k}", s.variable, "output", "output") for k, s in mp.measurements.items()}
    chan = {k: lookup(f"plant_channels.{k}", s.variable, "input", "input") for k, s in mp.plant_channels.items()}
    par = {k: lookup(f"parameters.{k}", k, "parameter", "parameter") for k in mp.parameters}
    used: dict[str, str] = {}
    for sec, group in (("commands", mp.commands), ("plant_channels", mp.plant_channels)):
        for k, s in group.items():
            if s.variable in used:
                problems.append(f"{sec}.{k}: FMU input '{s.variable}' is already mapped to {used[s.variable]}")
            used.setdefault(s.variable, f"{sec}.{k}")
    if problems:
        raise FmuMappingError(problems, source=mp.source)
    return MappedVariables(cmd, meas, chan, par)


# -- units (advice for ``wmr-hil validate``; a mapping's scale is the user's to choose) ------

#: our signal -> its SI dimension (exponents of kg, m, s, rad)
SIGNAL_DIMENSIONS: dict[str, tuple[int, int, int, int]] = {
    "tau_left_nm": (1, 2, -2, 0), "tau_right_nm": (1, 2, -2, 0),
    "x_m": (0, 1, 0, 0), "y_m": (0, 1, 0, 0), "theta_rad": (0, 0, 0, 1),
    "v_mps": (0, 1, -1, 0), "omega_radps": (0, 0, -1, 1),
    "wheel_left_radps": (0, 0, -1, 1), "wheel_right_radps": (0, 0, -1, 1),
    "delta_mass_kg": (1, 0, 0, 0), "delta_inertia_kgm2": (1, 2, 0, 0),
    "v_loss_frac": (0, 0, 0, 0), "omega_loss_frac": (0, 0, 0, 0),
}


def unit_of(md, v) -> tuple[str | None, Any]:
    """The variable's unit name and its BaseUnit (None where the FMU does not define it)."""
    name = v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) is not None else None)
    if name is None:
        return None, None
    for u in md.unitDefinitions:
        if u.name == name:
            return name, u.baseUnit
    return name, None


def unit_warnings(mp: PlantMapping, found: MappedVariables, md) -> list[str]:
    """Where a mapping's scale disagrees with the unit the FMU declares for the variable
    (a sign is the mapping's business: a wheel that counts backwards has scale -1)."""
    out: list[str] = []
    for sec, scaled, vars_, into_fmu in (("commands", mp.commands, found.commands, True),
                                         ("measurements", mp.measurements, found.measurements, False),
                                         ("plant_channels", mp.plant_channels, found.plant_channels, True)):
        for k, s in scaled.items():
            name, base = unit_of(md, vars_[k])
            if base is None:
                continue
            dims = (base.kg, base.m, base.s, base.rad)
            want = SIGNAL_DIMENSIONS[k]
            other = (base.A, base.K, base.mol, base.cd)
            if dims[:3] != want[:3] or any(other) or (base.rad and base.rad != want[3]):
                out.append(f"{sec}.{k}: FMU variable '{s.variable}' is in '{name}', which is not "
                           f"the dimension of {k}")
                continue
            expect = 1.0 / base.factor if into_fmu else base.factor
            if abs(abs(s.scale) - expect) > 1e-9 * expect:
                rule = "fmu = scale * ours" if into_fmu else "ours = scale * fmu"
                out.append(f"{sec}.{k}: FMU variable '{s.variable}' is in '{name}' "
                           f"(1 {name} = {base.factor:g} SI): {rule} wants scale = {expect:.10g} "
                           f"(or its negative), got {s.scale:g}")
    return out
