"""Configuration files -> typed, validated objects.

Every problem in a file is reported at once, each naming the field, the value and what
was expected (``ConfigError.problems``), e.g.
``controllers.toml: controllers.ipid.kp_v: must be >= 0, got -1.0``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import (AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag,
                      ValidationError, model_validator)

from wmr_hil.control.controllers import ControllerSpec
from wmr_hil.exceptions import ConfigError
from wmr_hil.config.inputs import read_toml
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.faults import FaultSpec, check_spec
from wmr_hil.resources import configs_dir
from wmr_hil.sensing.spec import (EstimatorModel, SensorsModel, check_against_rate, estimator_spec,
                             sensor_spec)
from wmr_hil.control.trajectories import Trajectory, make_trajectory


#: Every config model uses this: unknown keys refused, NaN and inf refused, and strict
#: types, so a TOML boolean is not a number (``true`` is not 1 kg), a string is not a
#: number ("5" is not 5), and a number is not a boolean. An integer is a valid float.
STRICT = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, strict=True)
_STRICT = STRICT

#: the strict number types of every config model (finite by STRICT)
Num = float
Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


def _nonzero(v: float) -> float:
    if v == 0:
        raise ValueError("must not be 0")
    return v


#: a rate that sets a direction: any finite value but zero
NonZero = Annotated[float, AfterValidator(_nonzero)]
#: longest run a scenario (or --duration) may ask for [s]: 1e6 s is 11.6 days, 1e9 ticks at 1 kHz
MAX_DURATION_S = 1e6


class RobotModel(BaseModel):
    model_config = _STRICT
    mass_kg: Pos = 15.0
    inertia_kgm2: Pos = 2.5
    wheel_radius_m: Pos = 0.1
    half_track_m: Pos = 0.5
    tau_max_nm: Pos = 20.0
    #: friction and motor lag (not in the paper: 0 = Table 1; see configs/robot_realistic.toml)
    wheel_viscous_friction_nms: NonNeg = 0.0
    wheel_coulomb_friction_nm: NonNeg = 0.0
    coulomb_smoothing_radps: Pos = 0.05
    motor_time_constant_s: NonNeg = 0.0

    def params(self) -> RobotParams:
        return RobotParams(**self.model_dump())


class ControllerModel(BaseModel):
    model_config = _STRICT
    inner: Literal["pid", "ipid"]
    observer: bool = False
    k_fo: Pos = 200.0
    k1: Pos
    k2: Pos
    lookahead_m: Pos
    v_max_mps: Pos = 3.0
    omega_max_radps: Pos = 3.0
    estimator_window_s: Pos = 0.02
    kp_v: NonNeg
    ki_v: NonNeg
    kd_v: NonNeg
    kp_omega: NonNeg
    ki_omega: NonNeg
    kd_omega: NonNeg
    #: where Delta_v_hat, Delta_omega_hat come from (wmr_hil/sensing/fused.py); default: the
    #: observer if ``observer``, else none. "truth" is the oracle's (the runner's handle)
    fault_estimate: Literal["none", "observer", "estimator", "truth"] | None = None
    #: compensate only once the detector has declared a fault (detect, then compensate)
    gated: bool = False
    #: the compensation's rate in the inner loop's y_d' (filtered, time constant)
    rate_feedforward: bool = False
    rate_filter_s: NonNeg = 0.0

    @model_validator(mode="after")
    def _fault_source(self):
        if self.observer and self.fault_estimate not in (None, "observer"):
            raise ValueError(f"observer = true and fault_estimate = '{self.fault_estimate}' "
                             "contradict each other: pick one")
        if self.fault_estimate == "observer" and not self.observer:
            raise ValueError("fault_estimate = 'observer' needs observer = true")
        return self

    def spec(self, name: str, model: RobotParams) -> ControllerSpec:
        gains = {k: getattr(self, k) for k in
                 ("kp_v", "ki_v", "kd_v", "kp_omega", "ki_omega", "kd_omega")}
        return ControllerSpec(
            name=name, model_free=self.inner == "ipid", observer=self.observer,
            k1=self.k1, k2=self.k2, lookahead_m=self.lookahead_m, gains=gains,
            k_fo=self.k_fo, estimator_window_s=self.estimator_window_s,
            v_max_mps=self.v_max_mps, omega_max_radps=self.omega_max_radps, model=model,
            fault_estimate=self.fault_estimate or "", gated=self.gated,
            rate_feedforward=self.rate_feedforward, rate_filter_s=self.rate_filter_s)


class ControllersFile(BaseModel):
    model_config = _STRICT
    controllers: dict[str, ControllerModel]


class _TrajectoryBase(BaseModel):
    model_config = _STRICT

    def build(self) -> Trajectory:
        params = self.model_dump()
        return make_trajectory(params.pop("kind"), **params)


class CircleModel(_TrajectoryBase):
    """Eq. (28): a circle of ``radius_m`` at ``rate_radps`` (its sign the direction)."""
    kind: Literal["circle"] = "circle"
    radius_m: Pos = 5.0
    rate_radps: NonZero = 0.3
    phase_rad: Num = 0.0
    center_x_m: Num = 0.0
    center_y_m: Num = 0.0


class FigureEightModel(_TrajectoryBase):
    kind: Literal["figure_eight"]
    size_m: Pos = 4.0
    rate_radps: NonZero = 0.2


class LineModel(_TrajectoryBase):
    kind: Literal["line"]
    x0_m: Num = 0.0
    y0_m: Num = 0.0
    heading_rad: Num = 0.0
    speed_mps: Pos = 1.0


TRAJECTORY_KINDS = ("circle", "figure_eight", "line")


def _trajectory_kind(v: Any) -> str | None:
    kind = v.get("kind", "circle") if isinstance(v, dict) else getattr(v, "kind", None)
    return kind if kind in TRAJECTORY_KINDS else None


#: ``[trajectory]``: one model per kind, each with its own typed keys (default: circle)
TrajectoryModel = Annotated[
    Union[Annotated[CircleModel, Tag("circle")], Annotated[FigureEightModel, Tag("figure_eight")],
          Annotated[LineModel, Tag("line")]],
    Discriminator(_trajectory_kind, custom_error_type="trajectory_kind",
                  custom_error_message=f"must be one of {', '.join(TRAJECTORY_KINDS)}")]


class InitialModel(BaseModel):
    model_config = _STRICT
    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0
    v_mps: float = 0.0
    omega_radps: float = 0.0

    def state(self) -> InitialState:
        return InitialState(**self.model_dump())


class EvaluationModel(BaseModel):
    model_config = _STRICT
    start_s: NonNeg = 5.0
    end_s: Pos | None = None
    #: the smallest velocity loss / yaw-rate loss the threshold detector (ideal sensing)
    #: must catch; it fires at these over detect_margin (wmr_hil/control/metrics.py)
    detect_dv_mps: Pos = 0.05
    detect_domega_radps: Pos = 0.05
    #: a fault of exactly those sizes settles at this many times the threshold
    detect_margin: Annotated[float, Field(ge=1)] = 2.0
    observer_settle_s: NonNeg = 0.05
    #: the scenario is meant to stop the run (e.g. a bus-off): compare expects that
    expect_stop: bool = False


class FaultEntry(BaseModel):
    """One scheduled fault (``[[faults]]``) or plant-channel profile (``[[model_error]]``).

    ``channel``: a plant channel (delta_mass_kg, delta_inertia_kgm2, v_loss_frac,
    omega_loss_frac), an actuator (tau_left, tau_right), a sensor (x_m, y_m, theta_rad,
    v_mps, omega_radps, wheel_left_radps, wheel_right_radps, or the groups pose, encoders)
    or ``bus``. ``kind`` says what happens (see :mod:`wmr_hil.seam.faults`); the magnitude
    follows ``profile`` over ``[start_s, end_s)``.
    """

    model_config = _STRICT
    channel: str
    kind: str = "plant"
    profile: Literal["step", "ramp", "sinusoid", "v_proportional_sinusoid"] = "step"
    start_s: NonNeg = 0.0
    end_s: Pos | None = None
    value: float = 0.0
    slope_per_s: float = 0.0
    offset: float = 0.0
    amplitude: float = 0.0
    omega_radps: float = 0.0
    phase_rad: float = 0.0
    probability: Annotated[float, Field(ge=0, le=1)] = 0.0
    burst_length: Annotated[int, Field(ge=1)] = 1
    delay_s: NonNeg = 0.0
    seed: int | None = None
    #: incipient fault: the magnitude rises linearly from 0 over this long [s]
    ramp_in_s: NonNeg = 0.0

    def spec(self, where: str, default_seed: int) -> FaultSpec:
        d = self.model_dump()
        d["end_s"] = math.inf if d["end_s"] is None else d["end_s"]
        d["seed"] = default_seed if d["seed"] is None else d["seed"]
        return FaultSpec(where=where, **d)


class IsolationModel(BaseModel):
    model_config = _STRICT
    #: wheel-speed residual [rad/s] above which a wheel is flagged (observer)
    wheel_threshold_radps: Pos = 0.3
    #: drive-torque residual [N m] above which a drive is flagged (i-PID's F_hat)
    torque_threshold_nm: Pos = 0.05
    #: ... and above this fraction of the torque asked of that drive
    torque_rel_threshold: Pos = 0.35
    #: ... plus this fraction of the friction the robot's model expects (its uncertainty)
    friction_rel_threshold: NonNeg = 0.25
    #: how long a flag must hold before it is reported [s]
    hold_s: Pos = 0.02
    #: a wheel is isolated when its residual is this many times the other's
    ratio: Annotated[float, Field(gt=1)] = 3.0


class ScenarioModel(BaseModel):
    model_config = _STRICT
    name: str
    description: str = ""
    duration_s: Annotated[float, Field(gt=0, le=MAX_DURATION_S)]
    control_rate_hz: Annotated[float, Field(ge=50, le=5000)] = 1000.0
    rk4_step_s: Pos = 0.001
    robot: str | None = None
    controllers: str | None = None
    trajectory: TrajectoryModel = CircleModel()
    initial: InitialModel = InitialModel()
    evaluation: EvaluationModel = EvaluationModel()
    #: base of the faults' seeds (fault i gets seed * 1000 + i unless it sets its own)
    seed: int = 0
    model_error: list[FaultEntry] = []
    faults: list[FaultEntry] = []
    #: isolation: which wheel/channel is at fault, from the controller's estimates
    isolation: IsolationModel | None = None
    #: what the robot measures (wmr_hil/sensing/sensors.py); none: ideal
    sensors: SensorsModel | None = None
    #: the controller-side state estimator and its detector (wmr_hil/sensing/estimator.py)
    estimator: EstimatorModel | None = None  # type: ignore[valid-type]


def _fmt_loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "(file)"


def _problems(err: ValidationError) -> list[str]:
    probs = []
    for e in err.errors():
        parts = tuple(p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-")))
        if len(parts) >= 2 and parts[0] == "trajectory" and parts[1] in TRAJECTORY_KINDS:
            parts = parts[:1] + parts[2:]  # the union's tag: the kind is not a key
        loc = _fmt_loc(parts)
        msg = e["msg"]
        typ = e["type"]
        if typ == "trajectory_kind":
            kind = e["input"].get("kind") if isinstance(e["input"], dict) else e["input"]
            probs.append(f"{loc}.kind: {msg}, got {kind!r}")
            continue
        msg = msg.replace("Value error, ", "")
        if typ == "extra_forbidden":
            probs.append(f"{loc}: unknown key (value {e['input']!r})")
            continue
        if typ == "missing":
            probs.append(f"{loc}: required, missing")
            continue
        msg = msg.replace("Input should be", "must be")
        probs.append(f"{loc}: {msg}, got {e['input']!r}")
    return probs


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
                 controllers_path: Path | None):
        self.model = model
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
        self.estimator = estimator_spec(model.estimator)

    def with_sensors(self, preset_name: str) -> "Scenario":
        """This scenario with its sensors replaced by a preset (``--sensors``), same seed."""
        import copy
        from wmr_hil.sensing.sensors import preset
        sc = copy.copy(self)
        sc.sensors = preset(preset_name).with_seed(self.sensors.seed)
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
        return {"path": str(self.path), **self.model.model_dump(),
                "robot_params": self.robot.__dict__ if hasattr(self.robot, "__dict__") else
                {k: getattr(self.robot, k) for k in self.robot.__slots__}}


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
                  controllers_path: str | Path | None = None) -> Scenario:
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
    return scenario_from_data(raw, p, robot_path, controllers_path)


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
            problems += check_against_rate(sens, estimator_spec(model.estimator),
                                           model.control_rate_hz)
    if model is not None and not problems:
        try:
            model.trajectory.build().sample(0.0)
        except (TypeError, ValueError) as exc:
            problems.append(f"trajectory: {exc}")
    return model, problems


def scenario_from_data(raw: dict[str, Any], path: str | Path, robot_path: str | Path | None = None,
                       controllers_path: str | Path | None = None) -> Scenario:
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
    return Scenario(model, p, robot, controllers, rp, cp)
