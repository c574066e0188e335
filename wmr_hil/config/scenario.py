"""Configuration files -> typed, validated objects.

Every problem in a file is reported at once, each naming the field, the value and what
was expected (``ConfigError.problems``), e.g.
``controllers.toml: controllers.ipid.kp_v: must be >= 0, got -1.0``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from wmr_hil.control.controllers import ControllerSpec
from wmr_hil.config.models import (  # noqa: F401 (re-exported: the schemas' old home)
    ControllerModel, ControllersFile, FaultEntry, InitialModel, IsolationModel, MAX_DURATION_S, RobotModel, STRICT, ScenarioModel, _problems)
from wmr_hil.exceptions import ConfigError
from wmr_hil.config.inputs import read_toml
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.faults import check_spec
from wmr_hil.resources import configs_dir
from wmr_hil.sensing.spec import assumed_spec, check_against_rate, estimator_spec, sensor_spec


def load_robot(path: str | Path) -> RobotParams:
    p = Path(path)
    raw = read_toml(p, "robot")
    try:
        return RobotModel.model_validate(raw).params()
    except ValidationError as exc:
        raise ConfigError(_problems(exc), source=p.name) from None


def robot_from_json(text: str | None, source: str = "--robot-json") -> RobotParams:
    """Robot parameters as a node process receives them (JSON), checked like robot.toml."""
    return _from_json(text, RobotModel, source).params() if text else RobotParams()


def initial_from_json(text: str | None, source: str = "--initial-json") -> InitialState:
    """The initial state as a node process receives it (JSON), checked like [initial]."""
    return _from_json(text, InitialModel, source).state() if text else InitialState()


def _from_json(text: str, model: type[BaseModel], source: str) -> Any:
    import json
    try:
        raw = json.loads(text)
    except ValueError as exc:
        raise ConfigError(f"not valid JSON: {exc}, got {text[:80]!r}", source=source) from None
    if not isinstance(raw, dict):
        raise ConfigError(f"expected a JSON object, got {text[:80]!r}", source=source)
    try:
        return model.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(_problems(exc), source=source) from None


def load_controllers(path: str | Path, model: RobotParams) -> dict[str, ControllerSpec]:
    p = Path(path)
    raw = read_toml(p, "controllers")
    try:
        cf = ControllersFile.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(_problems(exc), source=p.name) from None
    return {name: c.spec(name, model) for name, c in cf.controllers.items()}


class Scenario:
    """A validated scenario with everything it refers to resolved."""

    def __init__(self, model: ScenarioModel, path: Path, robot: RobotParams,
                 controllers: dict[str, ControllerSpec], robot_path: Path | None,
                 controllers_path: Path | None, plant_robot: Any = None):
        self.model = model
        #: the robot the plant really is (a PlantRobot), None: the robot file's
        self.plant_robot = plant_robot
        self.path = path
        self.name = model.name
        self.robot = robot
        self.controllers = controllers
        self.robot_path = robot_path
        self.controllers_path = controllers_path
        self.dt_s = 1.0 / model.control_rate_hz
        self.duration_s = model.duration_s
        self.rk4_step_s = model.rk4_step_s
        self.trajectory = model.trajectory.build()
        self.initial = model.initial.state()
        ev = model.evaluation
        self.eval_start_s = ev.start_s
        self.eval_end_s = ev.end_s if ev.end_s is not None else model.duration_s
        base = model.seed * 1000
        self.model_error = [e.spec(f"model_error[{i}]", base + i) for i, e in enumerate(model.model_error)]
        n = len(self.model_error)
        self.fault_list = [e.spec(f"faults[{i}]", base + n + i) for i, e in enumerate(model.faults)]
        #: everything the fault layer applies (model error first)
        self.faults = self.model_error + self.fault_list
        #: the first real fault (noise is sensing, not a fault: it never sets the onset)
        self.fault_onset_s = min((f.start_s for f in self.fault_list if f.kind != "noise"),
                                 default=None)
        self.isolation = model.isolation if model.isolation is not None else IsolationModel()
        #: the sensor model (ideal: none) and the estimator every fused controller runs;
        #: sensors are seeded like the faults (seed * 1000 + 500 unless set)
        self.sensors, _ = sensor_spec(model.sensors, base + 500)
        #: the sensor model the estimator and detector assume ([sensors.model]; else the truth)
        self.sensors_assumed, _ = assumed_spec(model.sensors, self.sensors)
        self.estimator = estimator_spec(model.estimator)

    def with_sensors(self, preset_name: str) -> "Scenario":
        """This scenario with its sensors replaced by a preset (``--sensors``), same seed."""
        import copy
        from wmr_hil.sensing.sensors import preset
        sc = copy.copy(self)
        sc.sensors = preset(preset_name).with_seed(self.sensors.seed)
        sc.sensors_assumed = sc.sensors  # a preset by name: its datasheet is the truth
        probs = check_against_rate(sc.sensors, sc.estimator, self.model.control_rate_hz)
        if probs:
            raise ConfigError(probs, source=self.path.name)
        return sc

    def controller(self, name: str) -> ControllerSpec:
        try:
            return self.controllers[name]
        except KeyError:
            raise ConfigError(
                f"controller: unknown '{name}'; {self.controllers_path or 'the controllers file'} "
                f"defines: {', '.join(self.controllers)}") from None

    def as_dict(self) -> dict[str, Any]:
        out = {"path": str(self.path), **self.model.model_dump(),
               "robot_params": self.robot.__dict__ if hasattr(self.robot, "__dict__") else
               {k: getattr(self.robot, k) for k in self.robot.__slots__}}
        if self.plant_robot is not None:
            out["plant_robot_params"] = self.plant_robot.as_dict(self.robot)
        return out


def _consistency(raw: dict[str, Any]) -> list[str]:
    """Cross-field checks, on the raw data so they run even when types failed elsewhere."""
    probs: list[str] = []

    def num(v: Any) -> float | None:
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None

    dur = num(raw.get("duration_s"))
    ev = raw.get("evaluation") if isinstance(raw.get("evaluation"), dict) else {}
    start = num(ev.get("start_s", 5.0))
    end = num(ev.get("end_s")) if "end_s" in ev else dur
    if dur is not None and dur > 0:
        if start is not None and start >= dur:
            probs.append(f"evaluation.start_s: must be < duration_s ({dur}), got {start}")
        if "end_s" in ev and end is not None and end > dur:
            probs.append(f"evaluation.end_s: must be <= duration_s ({dur}), got {end}")
    if start is not None and end is not None and "end_s" in ev and end <= start:
        probs.append(f"evaluation.end_s: must be > evaluation.start_s ({start}), got {end}")
    rate = num(raw.get("control_rate_hz", 1000.0))
    rk4 = num(raw.get("rk4_step_s", 0.001))
    if rate and rk4 and rate > 0 and rk4 > 0 and dur:
        n = dur * rate
        if abs(n - round(n)) > 1e-6:
            probs.append(f"duration_s: must be a whole number of control periods (1/{rate} s), got {dur}")
    for group in ("model_error", "faults"):
        entries = raw.get(group)
        if not isinstance(entries, list):
            continue
        for i, e in enumerate(entries):
            if not isinstance(e, dict):
                continue
            s = num(e.get("start_s", 0.0))
            if dur is not None and s is not None and s >= dur:
                probs.append(f"{group}[{i}].start_s: must be < duration_s ({dur}), got {s}")
    return probs


def load_scenario(path: str | Path, robot_path: str | Path | None = None,
                  controllers_path: str | Path | None = None,
                  plant_robot_path: str | Path | None = None) -> Scenario:
    """Load a scenario and the robot and controllers files it uses.

    The robot and controllers files are, in order: the argument, the scenario's own
    ``robot``/``controllers`` key (relative to the scenario), ``robot.toml`` /
    ``controllers.toml`` in the folder above the scenario's or beside it (the layout of
    ``configs/``: ``scenarios/`` next to ``robot.toml``), the packaged ``configs/``
    (:func:`wmr_hil.resources.configs_dir`, through ``importlib.resources``). Nothing is
    looked up from the repository or the working folder.
    """
    p = Path(path)
    raw = read_toml(p, "scenario")
    return scenario_from_data(raw, p, robot_path, controllers_path, plant_robot_path)


def _plant_robot(table: Any, where: Path, robot: RobotParams, source: str) -> Any:
    """A PlantRobot from a [plant_robot] table (``robot`` relative to ``where``)."""
    from wmr_hil.seam.plant_robot import PlantRobot
    given = table.model_dump()
    base_file = given.pop("robot")
    base = load_robot((where / base_file).resolve()) if base_file else None
    return PlantRobot.of(robot, base, **given)


def load_plant_robot(path: str | Path, robot: RobotParams) -> Any:
    """``--plant-robot FILE``: the keys of [plant_robot] at the top level (a robot file is one)."""
    from wmr_hil.config.models import PlantRobotModel
    p = Path(path)
    raw = read_toml(p, "plant robot")
    try:
        table = PlantRobotModel.model_validate(raw)
    except ValidationError as exc:
        raise ConfigError(_problems(exc), source=p.name) from None
    return _plant_robot(table, p.parent, robot, p.name)


def scenario_problems(raw: dict[str, Any]) -> tuple[ScenarioModel | None, list[str]]:
    """Validate raw scenario data (a parsed TOML table): the model and every problem."""
    problems: list[str] = []
    model = None
    try:
        model = ScenarioModel.model_validate(raw)
    except ValidationError as exc:
        problems += _problems(exc)
    problems += _consistency(raw)
    for group in ("model_error", "faults"):
        raw_entries = raw.get(group) if isinstance(raw.get(group), list) else []
        for i, entry in enumerate(raw_entries):
            try:  # entries that fail their types are already reported above
                e = FaultEntry.model_validate(entry)
            except ValidationError:
                continue
            spec = e.spec(f"{group}[{i}]", 0)
            problems += check_spec(spec)
            if group == "model_error" and spec.category not in ("plant", "?"):
                problems.append(f"{group}[{i}].channel: model error acts on plant channels "
                                f"only, got '{spec.channel}' (a {spec.category} channel: "
                                "declare it under [[faults]])")
    if model is not None:
        sens, probs = sensor_spec(model.sensors, model.seed * 1000 + 500)
        problems += probs
        if not probs:
            probs = assumed_spec(model.sensors, sens)[1]
            problems += probs
        if not probs:
            problems += check_against_rate(sens, estimator_spec(model.estimator),
                                           model.control_rate_hz)
    if model is not None and not problems:
        try:
            model.trajectory.build().sample(0.0)
        except (TypeError, ValueError) as exc:
            problems.append(f"trajectory: {exc}")
    return model, problems


def scenario_from_data(raw: dict[str, Any], path: str | Path, robot_path: str | Path | None = None,
                       controllers_path: str | Path | None = None,
                       plant_robot_path: str | Path | None = None) -> Scenario:
    """A scenario from raw data (as :func:`load_scenario` reads it from ``path``); the
    robot and controllers files are found relative to ``path`` as there."""
    p = Path(path)
    model, problems = scenario_problems(raw)
    if problems:
        raise ConfigError(problems, source=p.name)

    def pick(arg: str | Path | None, key: str | None, fname: str) -> Path:
        if arg is not None:
            return Path(arg)
        if key is not None:
            return (p.parent / key).resolve()
        # the scenario file's own surroundings (a packaged scenario's are the packaged
        # configs), then the package's configs
        scenario_dir = p.parent
        for cand in (scenario_dir.parent / fname, scenario_dir / fname):
            if cand.exists():
                return cand
        return configs_dir() / fname

    rp = pick(robot_path, model.robot, "robot.toml")
    cp = pick(controllers_path, model.controllers, "controllers.toml")
    robot = load_robot(rp)
    controllers = load_controllers(cp, robot)
    plant_robot = None
    if plant_robot_path is not None:  # --plant-robot FILE: over the scenario's table
        plant_robot = load_plant_robot(plant_robot_path, robot)
    elif model.plant_robot is not None:
        plant_robot = _plant_robot(model.plant_robot, p.parent, robot, p.name)
    return Scenario(model, p, robot, controllers, rp, cp, plant_robot)
