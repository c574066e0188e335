"""Checking a campaign without enumerating it: its size by arithmetic, each swept value
against the scenario's own schema, the files it names.

- :func:`count_runs`: scenarios x grid points x sample points x repeats x plants x
  controllers, multiplied out (a 10^9-run grid is counted, and refused, in microseconds);
- :func:`check_values`: every value a field can take is validated as the scenario file
  would be (:func:`~wmr_hil.config.scenario.scenario_problems`, and strictly typed: no
  string for a number, no float for a count): each value of each grid axis, each
  ``[set]`` value, and both ends of each sampled range (or each choice), so a
  ``uniform = [2.0, 3.0]`` on a loss fraction is refused before a point is drawn. A
  campaign of at most :data:`FULL_CHECK_POINTS` distinct scenario points is also checked
  point by point (combinations: ``evaluation.start_s`` against ``duration_s``...); a
  larger one is checked axis by axis, and each run's scenario is validated again in its
  worker before it runs (an invalid combination is a row with status ``error``);
- :func:`check_plant_files`: a plant option that names a file names one that exists.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from wmr_hil.config.scenario import ControllerModel, ScenarioModel, _problems, scenario_problems
from wmr_hil.seam.link import link_class, link_options

#: campaigns with at most this many distinct scenario points are validated point by point
FULL_CHECK_POINTS = 1000
#: plant options that name a file (beside any option ending in _config)
FILE_OPTIONS = ("plant_config", "link_config", "session_config")


def count_runs(spec: Any) -> tuple[int, str]:
    """The number of runs the campaign file asks for (before equal variants are merged),
    and the product that gives it, as text."""
    c = spec.campaign
    factors = [("scenarios", len(c.scenarios))]
    factors += [(f"grid {k!r}", len(v)) for k, v in spec.grid.items()]
    if spec.sample is not None:
        factors.append(("sample.n", spec.sample.n))
    factors += [("repeats", c.repeats), ("plants", len(c.plants)), ("controllers", len(c.controllers))]
    return math.prod(n for _, n in factors), " x ".join(f"{n} {what}" for what, n in factors)


def endpoints(dist: Any) -> list[tuple[Any, str]]:
    """The values that bound a distribution's draws, each with how to name it: both ends
    of ``integers``; ``lo`` and the largest float below ``hi`` of ``uniform`` and
    ``loguniform`` (their draws lie in [lo, hi)); every choice."""
    if dist.integers is not None:
        return [(x, repr(x)) for x in dict.fromkeys(dist.integers)]
    lo_hi = dist.uniform or dist.loguniform
    if lo_hi is not None:
        lo, hi = lo_hi
        return [(float(lo), repr(float(lo)))] + \
            ([(math.nextafter(hi, -math.inf), f"just below {float(hi)!r}")] if hi > lo else [])
    return [(x, repr(x)) for x in dist.choice]


def _strict_problems(raw: dict[str, Any], overrides: dict[str, Any]) -> list[str]:
    """Type problems of the overridden fields under strict validation (a TOML value of the
    field's own type: "3" is no number, 3.0 is no integer)."""
    try:
        ScenarioModel.model_validate(raw, strict=True)
    except ValidationError as exc:
        return [q for q in _problems(exc)
                if any(q.startswith(k + ":") or q.startswith(k + ".") or q.startswith(k + "[")
                       for k in overrides)]
    return []


def _scenario_problems(raw: dict[str, Any], overrides: dict[str, Any]) -> list[str]:
    _, probs = scenario_problems(raw)
    return list(dict.fromkeys(probs + _strict_problems(raw, overrides)))


def _assignments(assign: list[tuple[Any, Any]]) -> tuple[dict[str, Any], dict[str, Any]]:
    overrides: dict[str, Any] = {}
    gains: dict[str, Any] = {}
    for t, val in assign:
        for text, _ in t.scenario:
            overrides[text] = val
        for g in t.gains:
            gains[g] = val
    return overrides, gains


def check_values(bases: list[dict[str, Any]], spec: Any, targets: dict[str, Any],
                 sample_points: list[list[tuple[Any, Any]]], apply_overrides: Any,
                 key: Any) -> list[str]:
    """Problems of the values the campaign gives the scenario and controller fields (see
    the module's doc). ``key(section, k)`` names an entry as the file writes it."""
    problems: list[str] = []
    fixed = [(targets[k], v) for k, v in spec.fixed.items()]
    # what to validate: (label, assignments)
    cases: list[tuple[str, list[tuple[Any, Any]]]] = [("", fixed)]
    for k, vals in spec.grid.items():
        cases += [("", fixed + [(targets[k], v)]) for v in vals]
    if spec.sample is not None:
        for k, d in spec.sample.params.items():
            cases += [(f"{key('sample.params', k)}: {d.kind} = {getattr(d, d.kind)} draws {shown}: ",
                       fixed + [(targets[k], v)]) for v, shown in endpoints(d)]
    points = math.prod(len(v) for v in spec.grid.values()) * len(sample_points)
    if points <= FULL_CHECK_POINTS:
        axes = [[(targets[k], v) for v in vals] for k, vals in spec.grid.items()]
        cases += [("", fixed + list(g) + s) for g in itertools.product(*axes) for s in sample_points]
    seen: set[str] = set()
    for b in bases:
        for label, assign in cases:
            overrides, gains = _assignments(assign)
            ident = repr((b["label"], label, sorted(overrides.items(), key=str), sorted(gains.items(), key=str)))
            if ident in seen:
                continue
            seen.add(ident)
            for q in _scenario_problems(apply_overrides(b["data"], overrides), overrides):
                loc = q.split(":", 1)[0]
                named = {k: v for k, v in overrides.items()
                         if loc == k or loc.startswith(k + ".") or loc.startswith(k + "[")}
                shown = named or overrides
                msg = label + (f"scenario {b['label']!r} with "
                               + ", ".join(f"{k} = {v!r}" for k, v in shown.items()) + f": {q}"
                               if shown else f"scenario {b['label']!r}: {q}")
                if msg not in problems:
                    problems.append(msg)
            if gains:
                for cname in spec.campaign.controllers:
                    if cname not in b["controllers"]:
                        continue
                    try:
                        ControllerModel.model_validate({**b["controllers"][cname], **gains}, strict=True)
                    except ValidationError as exc:
                        for q in _problems(exc):
                            if q.split(":", 1)[0] in gains:
                                msg = f"{label}controller {cname!r} with gains.{q}"
                                if msg not in problems:
                                    problems.append(msg)
    return problems


def check_plant_files(plant: str, options: dict[str, Any], base: Path) -> list[str]:
    """A plant's options: each one the link takes, each file it names there."""
    from wmr_hil.resources import config_path

    problems = []
    try:
        cls = link_class(plant)
    except Exception:  # noqa: BLE001 - an unknown link is reported by the caller
        return []
    known = link_options(cls)
    files = set(FILE_OPTIONS) | set(getattr(cls, "cli_options", {}).values())
    for k, val in options.items():
        where = f"plant_options.{plant}.{k}"
        if known is not None and k not in known:
            problems.append(f"{where}: link {plant!r} takes no option {k!r}; it takes: "
                            f"{', '.join(o for o in known if o not in ('robot', 'initial', 'dt_s', 'rk4_step_s'))}")
            continue
        if not (isinstance(val, str) and (k in files or k.endswith("_config"))):
            continue
        p = Path(val).expanduser()
        packaged = k == "plant_config" and not p.suffix and p.name == val \
            and config_path("plants", f"{val}.toml").is_file()
        if packaged:
            continue
        if not p.is_file():
            at = p if p.is_absolute() else base / p
            problems.append(f"{where}: file not found: {val!r} (looked for {at}"
                            + (" and for a packaged plant mapping of that name" if k == "plant_config" else "")
                            + ")")
    return problems
