"""A plant mapping checked against its FMU's model description: every mapped name exists
with the right causality and type (all problems reported at once)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .mapping import FmuMappingError, PlantMapping

REAL_TYPES = ("Real", "Float64")


@dataclass(frozen=True)
class MappedVariables:
    """Our signal -> the FMU's ModelVariable, per mapping section."""

    commands: dict[str, Any]
    measurements: dict[str, Any]
    plant_channels: dict[str, Any]
    parameters: dict[str, Any]


def lookup_variables(mp: PlantMapping, md) -> MappedVariables:
    """Check every mapped name against the model description ``md`` (fmpy's)."""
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
        if v.type not in REAL_TYPES:
            problems.append(f"{where}: FMU {what} '{var}' is of type {v.type}; only Real/Float64 are supported")
            return None
        return v

    cmd = {k: lookup(f"commands.{k}", s.variable, "input", "input") for k, s in mp.commands.items()}
    meas = {k: lookup(f"measurements.{k}", s.variable, "output", "output") for k, s in mp.measurements.items()}
    chan = {k: lookup(f"plant_channels.{k}", s.variable, "input", "input") for k, s in mp.plant_channels.items()}
    par = {k: lookup(f"parameters.{k}", k, "parameter", "parameter") for k in mp.parameters}
    if problems:
        raise FmuMappingError(problems, source=mp.source)
    return MappedVariables(cmd, meas, chan, par)
