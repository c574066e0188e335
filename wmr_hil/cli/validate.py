"""``wmr-hil validate``: any config file, recognised by its content, checked as the run
would check it, without running anything.

- a scenario (``duration_s``, ``trajectory``, ``[[faults]]`` ...): :func:`~wmr_hil.config.scenario.load_scenario`
  with the robot and controllers files it uses;
- every config file kind a link declares (``Link.config_kinds``, read through the link
  registry, plug-ins included), checked by the link class's ``check_config``: a plant
  mapping against its FMU's model description (``fmu``), a CAN link config or a ``.dbc``
  (``can``), a zenoh session config (``.json5``) or key table (``zenoh``) ...;
- a robot file (Table 1's fields) or a controllers file (``[controllers]``);
- a campaign file (``[campaign]``): expanded into its runs, each variant validated.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, Callable

from wmr_hil.exceptions import ConfigError, LinkInitializationError
from wmr_hil.seam.link import ConfigKind

_SCENARIO_KEYS = {"name", "duration_s", "trajectory", "initial", "evaluation", "faults",
                  "model_error", "control_rate_hz", "isolation"}


def _via_link(link: str) -> Callable[[Path], dict[str, Any]]:
    def check(path: Path) -> dict[str, Any]:
        from wmr_hil.seam.link import link_class
        return link_class(link).check_config(path)
    return check


def link_kinds() -> list[tuple[ConfigKind, str]]:
    """Every config file kind the registered links declare, with the link's name, in the
    order they are tried. A link that cannot be imported here (an optional transport not
    installed) declares nothing."""
    from wmr_hil.seam.link import link_class
    from wmr_hil.seam.registry import LINKS
    out = []
    for name in LINKS.names():
        try:
            cls = link_class(name)
        except LinkInitializationError:
            continue
        out.extend((kind, name) for kind in cls.config_kinds)
    return sorted(out, key=lambda kn: (kn[0].rank, kn[1]))


def _scenario(path: Path) -> dict[str, Any]:
    from wmr_hil.config.scenario import load_scenario
    sc = load_scenario(path)
    chans = sorted({f.channel for f in sc.faults if f.category == "plant"})
    return {"kind": "scenario", "warnings": [], "lines": [
        f"{sc.name}: {sc.duration_s:g} s at {1 / sc.dt_s:g} Hz, {len(sc.model_error)} model "
        f"error(s), {len(sc.fault_list)} fault(s); robot {sc.robot_path}, controllers "
        f"{sc.controllers_path} ({', '.join(sc.controllers)}); plant channels used: "
        f"{', '.join(chans) or 'none'}"]}


def _robot(path: Path) -> dict[str, Any]:
    from wmr_hil.config.scenario import load_robot
    r = load_robot(path)
    return {"kind": "robot file", "warnings": [], "lines": [f"m = {r.mass_kg:g} kg, I = "
            f"{r.inertia_kgm2:g} kg m^2, r = {r.wheel_radius_m:g} m, R = {r.half_track_m:g} m"]}


def _controllers(path: Path) -> dict[str, Any]:
    from wmr_hil.config.scenario import load_controllers, load_robot
    from wmr_hil.resources import config_path
    names = list(load_controllers(path, load_robot(config_path("robot.toml"))))
    return {"kind": "controllers file", "warnings": [], "lines": [", ".join(names)]}


def _campaign(path: Path) -> dict[str, Any]:
    from wmr_hil.campaign.variants import load_campaign
    c = load_campaign(path)
    return {"kind": "campaign file", "warnings": [], "lines": [
        f"{c.name}: {len(c.variants)} run(s) over {', '.join(c.swept) or 'no swept field'}"]}


def recognise(path: Path, data: dict[str, Any] | None,
              kinds: list[tuple[ConfigKind, str]] | None = None
              ) -> tuple[str, Callable[[Path], dict[str, Any]]]:
    """What a file is, from its suffix and its top-level keys: a kind a link declares
    (``kinds``, default :func:`link_kinds`), or one of wmr-hil's own files."""
    kinds = link_kinds() if kinds is None else kinds
    suffix = path.suffix.lower()
    keys = set(data or {})
    for kind, link in kinds:
        if kind.matches(suffix, None if data is None else keys) \
                and not (kind.not_in_scenario and keys & _SCENARIO_KEYS):
            return kind.label, _via_link(link)
    if "campaign" in keys:
        return "campaign file", _campaign
    if "controllers" in keys:
        return "controllers file", _controllers
    if keys & _SCENARIO_KEYS:
        return "scenario", _scenario
    from wmr_hil.config.scenario import RobotModel
    if keys and keys <= set(RobotModel.model_fields):
        return "robot file", _robot
    raise ConfigError(
        f"not a file 'wmr-hil validate' knows: top-level keys {', '.join(sorted(keys)) or 'none'}; "
        "expected a scenario (name, duration_s, trajectory, faults ...), "
        + "".join(f"{kind.hint}, " for kind, _ in kinds)
        + "a robot file, a controllers file ([controllers]) or a campaign file ([campaign])",
        source=str(path))


def validate_file(arg: str) -> dict[str, Any]:
    """Recognise and check one file (a path, or a packaged scenario name)."""
    from wmr_hil.config.inputs import read_text
    from wmr_hil.resources import resolve_scenario
    path = resolve_scenario(arg)  # a path that exists, or a packaged scenario's name
    data = None
    kinds = link_kinds()
    if not any(path.suffix.lower() in kind.suffixes for kind, _ in kinds):  # else not TOML
        try:
            data = tomllib.loads(read_text(path, str(path)))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(
                f"not valid TOML: {exc}; a string value (an FMU variable name, a path) must be "
                f"quoted, x_m = {{ variable = \"body.pos.x\" }}, and so must a key with dots in "
                f"it, \"body.mass\" = \"robot.mass_kg\"", source=str(path)) from None
    kind, check = recognise(path, data, kinds)
    report = check(path)
    report.setdefault("kind", kind)
    return report
