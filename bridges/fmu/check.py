"""``wmr-hil validate`` on a plant mapping: the mapping checked against its FMU's model
description (names, causality, variability, types, the platform binary, the units it
declares), then against the plant's motion (the start-up probe, :mod:`.probe`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from wmr_hil.control.signals import PLANT_CHANNELS

from .archive import check_binary, inspect_fmu
from .mapping import load_mapping
from .variables import lookup_variables, unit_of, unit_warnings

#: what a plant without the channel gets instead (wmr_hil.seam.realise)
_WITHOUT = {"delta_mass_kg": "emulated", "delta_inertia_kgm2": "emulated",
            "v_loss_frac": "refused", "omega_loss_frac": "refused"}


def check_mapping_file(path: str | Path, link_cls: Any = None) -> dict[str, Any]:
    """Check a plant mapping file against its FMU; raises on the first failing stage
    (FmuMappingError / LinkConfigError: bad input). Returns ``{"kind", "lines",
    "warnings"}``: what was checked, and advice (a scale that disagrees with a unit).
    ``link_cls`` (the fmu link class) runs the motion probe."""
    mp = load_mapping(path)
    info = inspect_fmu(mp)
    md = info.model_description
    found = lookup_variables(mp, md)
    check_binary(mp, info)
    tok = "guid" if info.fmi_version == "2.0" else "instantiationToken"
    lines = [f"FMU '{md.modelName}' (FMI {info.fmi_version}, {tok} {md.guid}), {info.file}"]

    def show(sec: str, scaled: dict, vars_: dict) -> None:
        for k, s in scaled.items():
            v = vars_[k]
            unit = unit_of(md, v)[0]
            conv = "" if (s.scale, s.offset) == (1.0, 0.0) else f", scale {s.scale:g}" + \
                (f", offset {s.offset:g}" if s.offset else "")
            lines.append(f"  {sec}.{k} -> '{s.variable}' ({v.causality}, {v.variability}, {v.type}"
                         f"{', ' + unit if unit else ''}{conv})")

    show("commands", mp.commands, found.commands)
    show("measurements", mp.measurements, found.measurements)
    m = mp.measurements
    derived = [p for p in (("v_mps", "omega_radps"), ("wheel_left_radps", "wheel_right_radps"))
               if not all(k in m for k in p)]
    for pair in derived:
        lines.append(f"  measurements: {' and '.join(pair)} derived from the other pair "
                     f"(robot.wheel_radius_m, robot.half_track_m)")
    show("plant_channels", mp.plant_channels, found.plant_channels)
    missing = [c for c in PLANT_CHANNELS if c not in mp.plant_channels]
    if missing:
        lines.append("  plant channels not offered: " + ", ".join(
            f"{c} ({_WITHOUT[c]} when a scenario needs it)" for c in missing))
    for k, p in mp.parameters.items():
        v = found.parameters[k]
        what = p.ref if p.ref is not None else repr(p.value)
        conv = "" if (p.scale, p.offset) == (1.0, 0.0) else f" x {p.scale:g}" + (f" + {p.offset:g}" if p.offset else "")
        key = f'"{k}"' if "." in k else k  # as it must be written in TOML
        lines.append(f"  parameters.{key} = {what}{conv} ({v.variability}"
                     f"{', ' + unit_of(md, v)[0] if unit_of(md, v)[0] else ''})")
    initial = sorted({p.ref.partition(".")[2] for p in mp.parameters.values()
                      if p.ref and p.ref.startswith("initial.")})
    lines.append(f"  initial state from the scenario: {', '.join(initial) or 'none'}"
                 + ("" if len(initial) == 5 else
                    " (a scenario whose initial state sets another field is refused at start)"))
    warnings = unit_warnings(mp, found, md)
    if mp.motion_probe and link_cls is not None:  # against the plant's motion, as a run checks it
        from .probe import PHASE_STEPS

        from .mapping import FmuMappingError

        try:
            link_cls(plant_config=path).close()  # raises FmuMappingError naming each field that disagrees
        except FmuMappingError as exc:  # with the declared units' advice, which often says why
            raise FmuMappingError(exc.problems + [f"(the FMU's declared unit) {w}" for w in warnings],
                                  source=exc.source) from None
        lines.append(f"  motion probe ({2 * PHASE_STEPS} steps of 1 ms open loop from rest at the origin, "
                     "robot.toml): the pose, the body velocities and the commands agree")
    return {"kind": "plant mapping", "lines": lines, "warnings": warnings}
