"""A campaign file -> its variants: plain argument sets, one per run, each with a stable id.

A variant is a plain dict (it crosses to the workers as it is): the base scenario's raw
data and the overrides to apply to it, the controller (with its raw table and the gains
to override), the plant link and its options, the seed and the repeat. Its ``run_id`` is
a hash of exactly those parameters, so the same campaign file gives the same variants
with the same ids, whichever machine expands it and in whichever order they run.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from wmr_hil.config.scenario import ControllerModel, RobotModel, Scenario, ScenarioModel, _problems, \
    load_scenario, scenario_problems
from wmr_hil.config.inputs import read_toml
from wmr_hil.exceptions import ConfigError
from wmr_hil.seam.registry import LINKS
from wmr_hil.resources import resolve_scenario
from wmr_hil.campaign.paths import check_path, parse_path, set_path
from wmr_hil.campaign.spec import CampaignFile, Distribution, Target, load_campaign_file
from wmr_hil.campaign.checks import check_plant_files, check_values, count_runs
from wmr_hil.campaign.schema import column_types

#: at most this many problems are listed (a bad grid value recurs in many variants)
MAX_PROBLEMS = 40


def _json(o: Any) -> str:
    return json.dumps(o, sort_keys=True, separators=(",", ":"), default=str)


def run_id(v: dict[str, Any]) -> str:
    """The stable id of a run: a hash of its parameters and seed."""
    ident = {k: v[k] for k in ("scenario", "controller", "plant", "plant_options", "overrides",
                               "gains", "robot", "controllers_file")}
    return hashlib.sha256(_json(ident).encode()).hexdigest()[:16]


def apply_overrides(data: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    raw = copy.deepcopy(data)
    for path, value in overrides.items():
        set_path(raw, parse_path(path), copy.deepcopy(value))
    return raw


def build_scenario(v: dict[str, Any]) -> Scenario:
    """The run's :class:`~wmr_hil.config.scenario.Scenario`, from the variant alone (no file is
    read: a worker on another host needs nothing but the package)."""
    raw = apply_overrides(v["scenario_data"], v["overrides"])
    model, problems = scenario_problems(raw)
    if problems:
        raise ConfigError(problems, source=v["scenario"])
    robot = RobotModel.model_validate(v["robot_data"]).params()
    spec = ControllerModel.model_validate({**v["controller_data"], **v["gains"]}).spec(v["controller"], robot)
    return Scenario(model, Path(v["scenario_path"]), robot, {v["controller"]: spec}, None, None)


def _py(x: Any) -> Any:
    """numpy scalars -> plain Python (rows and ids hold plain values only)."""
    return x.item() if isinstance(x, np.generic) else x


def draw(dist: Distribution, rng: np.random.Generator) -> Any:
    if dist.uniform is not None:
        return float(rng.uniform(*dist.uniform))
    if dist.loguniform is not None:
        lo, hi = dist.loguniform
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    if dist.integers is not None:
        return int(rng.integers(dist.integers[0], dist.integers[1], endpoint=True))
    return _py(dist.choice[int(rng.integers(0, len(dist.choice)))])


class Campaign:
    """A validated campaign: its variants, where it came from, what to report."""

    def __init__(self, path: Path, text: str, spec: CampaignFile, variants: list[dict[str, Any]],
                 swept: list[str], columns: list[str], metrics: list[str], base_files: dict[str, str],
                 duplicates: int):
        self.path = path
        self.text = text
        self.spec = spec
        self.name = spec.campaign.name
        self.variants = variants
        #: swept fields (row columns), in file order
        self.swept = swept
        #: parameter columns of every row, in order
        self.columns = columns
        #: metric columns kept
        self.metrics = metrics
        #: base scenario, robot and controllers files -> sha256 of their contents
        self.base_files = base_files
        #: variants dropped because another had the same parameters (same run id)
        self.duplicates = duplicates

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()


def _key(section: str, k: str) -> str:
    """A campaign key as written in TOML: grid."faults[0].value", set.duration_s."""
    return f"{section}.{k}" if k.replace("_", "").replace("-", "").isalnum() else f'{section}."{k}"'


def _relative(arg: str, base: Path) -> Path:
    """A file named in the campaign: relative to the campaign file if it is there."""
    p = Path(arg).expanduser()
    return base / p if not p.is_absolute() and (base / p).exists() else p


def _resolve_scenario(arg: str, base: Path) -> Path:
    p = _relative(arg, base)
    return p if p.exists() else resolve_scenario(arg)


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _plant_options(spec: CampaignFile, base: Path, problems: list[str]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for plant, opts in spec.plant_options.items():
        if plant not in spec.campaign.plants:
            problems.append(f"plant_options.{plant}: not one of campaign.plants "
                            f"({', '.join(spec.campaign.plants)})")
            continue
        o = {}
        for k, val in opts.items():  # file options are relative to the campaign file
            if isinstance(val, str) and k.endswith("_config") and not Path(val).is_absolute() \
                    and (base / val).exists():
                val = str((base / val).resolve())
            o[k] = val
        problems += check_plant_files(plant, o, base)
        out[plant] = o
    return out


def load_campaign(path: str | Path) -> Campaign:
    """Read, validate and expand a campaign file; every problem at once (ConfigError)."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"campaign: {str(p)!r} is a folder, expected a campaign file (.toml)")
    raw = read_toml(p, "campaign")
    text = p.read_text(encoding="utf-8")
    spec, problems = load_campaign_file(raw)
    if spec is None:
        raise ConfigError(problems, source=p.name)
    c = spec.campaign
    base = p.parent
    # the size first, by arithmetic: a campaign too large is refused before anything is loaded
    count, product = count_runs(spec)
    if count > c.max_runs:
        raise ConfigError(problems + [f"campaign: {count:,} runs ({product}) exceed campaign.max_runs = "
                                      f"{c.max_runs:,}; sweep fewer values, or raise max_runs"], source=p.name)
    # targets
    keys = {"set": list(spec.fixed), "grid": list(spec.grid),
            "sample.params": list(spec.sample.params) if spec.sample else []}
    targets: dict[str, Target] = {}
    owner: dict[str, str] = {}
    for section, ks in keys.items():
        for k in ks:
            t = Target(k)
            problems += [f"{_key(section, k)}: {q}" for q in t.problems]
            targets[k] = t
            for f in t.fields:
                if f in owner:
                    problems.append(f"{_key(section, k)}: sets {f}, which {owner[f]} sets already")
                owner[f] = _key(section, k)
    # base scenarios, robots, controllers
    bases: list[dict[str, Any]] = []
    base_files: dict[str, str] = {}
    robot_arg = str(_relative(c.robot, base)) if c.robot else None
    ctrl_arg = str(_relative(c.controllers_file, base)) if c.controllers_file else None
    for i, name in enumerate(c.scenarios):
        try:
            sp = _resolve_scenario(name, base)
            sc = load_scenario(sp, robot_arg, ctrl_arg)
        except ConfigError as exc:
            problems.append(f"campaign.scenarios[{i}]: {name!r}: {exc}")
            continue
        sraw = read_toml(sp, "scenario")
        ctrl_raw = read_toml(sc.controllers_path, "controllers").get("controllers", {})
        for j, cname in enumerate(c.controllers):
            if cname not in ctrl_raw:
                problems.append(f"campaign.controllers[{j}]: {cname!r} is not in {sc.controllers_path} "
                                f"(used by scenario {name!r}); it defines: {', '.join(ctrl_raw)}")
        for k, t in targets.items():
            for text_, parts in t.scenario:
                why = check_path(ScenarioModel, sraw, parts)
                if why is not None:
                    sec = next(s for s, ks in keys.items() if k in ks)
                    problems.append(f"{_key(sec, k)}: scenario {name!r} has no field {text_}: {why}")
        for f in (sp, sc.robot_path, sc.controllers_path):
            base_files[str(Path(f).resolve())] = _sha(Path(f))
        bases.append({"label": name, "path": str(sp), "data": sraw,
                      "robot": read_toml(sc.robot_path, "robot"), "controllers": ctrl_raw, "scenario": sc})
    links = LINKS.names()
    for j, plant in enumerate(c.plants):
        if plant not in links:
            problems.append(f"campaign.plants[{j}]: unknown link {plant!r}; known links are: {', '.join(links)}")
    plant_opts = _plant_options(spec, base, problems)
    if problems:
        raise ConfigError(problems, source=p.name)

    # expansion: scenario x grid x sample x repeat x plant x controller
    grid_axes = [(targets[k], vals) for k, vals in spec.grid.items()]
    sample_points: list[list[tuple[Target, Any]]] = [[]]
    if spec.sample is not None:
        rng = np.random.default_rng(spec.sample.seed)
        sample_points = [[(targets[k], draw(d, rng)) for k, d in spec.sample.params.items()]
                         for _ in range(spec.sample.n)]
    problems += check_values(bases, spec, targets, sample_points, apply_overrides, _key)
    fixed = [(targets[k], v) for k, v in spec.fixed.items()]
    variants: list[dict[str, Any]] = []
    seen: set[str] = set()
    duplicates = 0
    for b in bases:
        for gpoint in itertools.product(*[[(t, v) for v in vals] for t, vals in grid_axes]):
            for spoint in sample_points:
                assign = fixed + list(gpoint) + spoint
                overrides: dict[str, Any] = {}
                gains: dict[str, Any] = {}
                for t, val in assign:
                    for text_, _ in t.scenario:
                        overrides[text_] = _py(val)
                    for g in t.gains:
                        gains[g] = _py(val)
                seed0 = overrides.get("seed", b["data"].get("seed", 0))
                duration = overrides.get("duration_s", b["data"].get("duration_s"))
                timeout_s = c.run_timeout_factor * float(duration) + c.run_timeout_margin_s
                for r in range(c.repeats):
                    ov = dict(overrides)
                    if c.repeats > 1 or "seed" in ov:
                        ov["seed"] = seed0 + r if isinstance(seed0, int) and not isinstance(seed0, bool) else seed0
                    for plant in c.plants:
                        for cname in c.controllers:
                            v = {"scenario": b["label"], "scenario_path": b["path"],
                                 "scenario_data": b["data"], "robot_data": b["robot"],
                                 "controller": cname, "controller_data": b["controllers"][cname],
                                 "plant": plant, "plant_options": plant_opts.get(plant, {}),
                                 "overrides": ov, "gains": gains, "repeat": r,
                                 "robot": c.robot, "controllers_file": c.controllers_file,
                                 "seed": ov.get("seed", seed0), "timeout_s": timeout_s}
                            v["run_id"] = rid = run_id(v)
                            if rid in seen:
                                duplicates += 1
                                continue
                            seen.add(rid)
                            variants.append(v)
    metrics = _metric_names(bases, c.controllers, c.metrics, problems)
    swept = [f for k in list(spec.grid) + (list(spec.sample.params) if spec.sample else [])
             for f in targets[k].fields]
    fixed_fields = [f for k in spec.fixed for f in targets[k].fields]
    problems += _check_report(spec, swept, metrics)
    for v in variants:
        v["metrics"] = metrics
        v["reuse"] = c.reuse_instances
    if problems:
        raise ConfigError(_capped(problems), source=p.name)
    columns = ["scenario", "controller", "plant", "seed", "repeat"] + \
        [f for f in fixed_fields + swept if f != "seed"]
    camp = Campaign(p, text, spec, variants, swept, columns, metrics, base_files, duplicates)
    camp.count, camp.product = count, product
    camp.types = column_types(camp, bases, targets)
    return camp


def _capped(problems: list[str]) -> list[str]:
    if len(problems) > MAX_PROBLEMS:
        return problems[:MAX_PROBLEMS] + [f"... and {len(problems) - MAX_PROBLEMS} more"]
    return problems


def _metric_names(bases: list[dict[str, Any]], controllers: list[str], wanted: list[str] | None,
                  problems: list[str]) -> list[str]:
    """The metric columns: the names a run really reports (a two-tick probe run of each
    base scenario and controller on the reference plant), or the chosen subset of them."""
    from wmr_hil.campaign.results import probe_metrics

    known: list[str] = []
    for b in bases:
        b["probed"] = {}
        for cname in controllers:
            for k, val in probe_metrics(b["scenario"], cname).items():
                b["probed"].setdefault(k, []).append(val)
                if k not in known:
                    known.append(k)
    if wanted is None:
        return known
    for i, m in enumerate(wanted):
        if m not in known:
            problems.append(f"campaign.metrics[{i}]: unknown metric {m!r}; runs report: {', '.join(known)}")
    return list(wanted)


def _check_report(spec: CampaignFile, swept: list[str], metrics: list[str]) -> list[str]:
    r = spec.report
    problems = []
    if r.fault_size is not None and r.fault_size not in swept:
        problems.append(f"report.fault_size: {r.fault_size!r} is not a swept field; swept: {', '.join(swept) or 'none'}")
    for i, f in enumerate(r.success_map or []):
        if f not in swept:
            problems.append(f"report.success_map[{i}]: {f!r} is not a swept field; swept: {', '.join(swept) or 'none'}")
    if r.success_max is not None and r.success_metric not in metrics:
        problems.append(f"report.success_metric: {r.success_metric!r} is not among the kept metrics: {', '.join(metrics)}")
    return problems
