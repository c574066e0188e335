"""The config files' schemas (pydantic, strict): robot, controllers, trajectory, initial
state, evaluation, faults, isolation and the scenario file that holds them; and the one
rendering of a validation error as problems naming the field, the value and what was
expected (:func:`_problems`). Loading, defaults and cross-checks: :mod:`wmr_hil.config.scenario`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Any, Literal, Union

from pydantic import (AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag,
                      ValidationError, create_model, model_validator)

from wmr_hil.control.controllers import ControllerSpec
from wmr_hil.control.params import InitialState, RobotParams
from wmr_hil.seam.faults import FaultSpec
from wmr_hil.seam.schedule import Magnitude
from wmr_hil.control.trajectories import Trajectory, make_trajectory
from wmr_hil.sensing.spec import EstimatorModel, SensorsModel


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


def _schema_of(dc: type, base: type[BaseModel], limits: dict[str, Any]) -> Any:
    """The strict model of the dataclass ``dc``: its fields, in order, with its defaults
    (declared once, there), each of the type ``limits`` gives it (default: a float)."""
    unknown = set(limits) - {f.name for f in dataclasses.fields(dc)}
    if unknown:
        raise TypeError(f"{base.__name__}: limits for fields that {dc.__name__} does not have: "
                        f"{sorted(unknown)}")
    return create_model(base.__name__.lstrip("_"), __base__=base, __module__=__name__,
                        **{f.name: (limits.get(f.name, float), f.default)
                           for f in dataclasses.fields(dc)})


class _RobotModel(BaseModel):
    """robot.toml's ``[robot]``: the fields of :class:`~wmr_hil.control.params.RobotParams`."""

    model_config = _STRICT

    def params(self) -> RobotParams:
        return RobotParams(**self.model_dump())


#: friction and motor lag are not in the paper (0 = Table 1; see configs/robot_realistic.toml)
RobotModel = _schema_of(RobotParams, _RobotModel, {
    "mass_kg": Pos, "inertia_kgm2": Pos, "wheel_radius_m": Pos, "half_track_m": Pos,
    "tau_max_nm": Pos, "wheel_viscous_friction_nms": NonNeg, "wheel_coulomb_friction_nm": NonNeg,
    "coulomb_smoothing_radps": Pos, "motor_time_constant_s": NonNeg})


_ROBOT_LIMITS = {
    "mass_kg": Pos, "inertia_kgm2": Pos, "wheel_radius_m": Pos, "half_track_m": Pos,
    "tau_max_nm": Pos, "wheel_viscous_friction_nms": NonNeg, "wheel_coulomb_friction_nm": NonNeg,
    "coulomb_smoothing_radps": Pos, "motor_time_constant_s": NonNeg}


class _PlantRobotModel(BaseModel):
    """A scenario's ``[plant_robot]`` (or ``--plant-robot FILE``, the same keys at the top
    level, so a robot file is one): the robot the plant really is, where it differs from
    the robot file the controllers are built on (issue 24). Unset fields: the robot
    file's. ``wheel_radius_left_m`` / ``_right_m``: each wheel's own radius (default
    ``wheel_radius_m``); ``robot``: a robot file (relative to the scenario) to start from."""

    model_config = _STRICT
    robot: str | None = None
    wheel_radius_left_m: Pos | None = None
    wheel_radius_right_m: Pos | None = None


PlantRobotModel = create_model(
    "PlantRobotModel", __base__=_PlantRobotModel, __module__=__name__,
    **{f.name: (_ROBOT_LIMITS.get(f.name, float) | None, None)
       for f in dataclasses.fields(RobotParams)})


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


class _InitialModel(BaseModel):
    """A scenario's ``[initial]``: the fields of :class:`~wmr_hil.control.params.InitialState`."""

    model_config = _STRICT

    def state(self) -> InitialState:
        return InitialState(**self.model_dump())


InitialModel = _schema_of(InitialState, _InitialModel, {})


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


class _FaultEntry(BaseModel):
    """One scheduled fault (``[[faults]]``) or plant-channel profile (``[[model_error]]``).

    ``channel``: a plant channel (delta_mass_kg, delta_inertia_kgm2, v_loss_frac,
    omega_loss_frac), an actuator (tau_left, tau_right), a sensor (x_m, y_m, theta_rad,
    v_mps, omega_radps, wheel_left_radps, wheel_right_radps, or the groups pose, encoders)
    or ``bus``. ``kind`` says what happens (see :mod:`wmr_hil.seam.faults`); the magnitude
    (the fields of :class:`~wmr_hil.seam.schedule.Magnitude`: value, slope_per_s, offset,
    amplitude, omega_radps, phase_rad, ramp_in_s) follows ``profile`` over ``[start_s, end_s)``.
    """

    model_config = _STRICT
    channel: str
    kind: str = "plant"
    profile: Literal["step", "ramp", "sinusoid", "v_proportional_sinusoid"] = "step"
    start_s: NonNeg = 0.0
    end_s: Pos | None = None
    probability: Annotated[float, Field(ge=0, le=1)] = 0.0
    burst_length: Annotated[int, Field(ge=1)] = 1
    delay_s: NonNeg = 0.0
    seed: int | None = None

    def spec(self, where: str, default_seed: int) -> FaultSpec:
        d = self.model_dump()
        d["end_s"] = math.inf if d["end_s"] is None else d["end_s"]
        d["seed"] = default_seed if d["seed"] is None else d["seed"]
        return FaultSpec(where=where, **d)


#: the incipient fault's ramp_in_s: the magnitude rises linearly from 0 over this long [s]
FaultEntry = _schema_of(Magnitude, _FaultEntry, {"ramp_in_s": NonNeg})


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
    #: wheels differing by more than this (but less than ``ratio``): "ambiguous", with the
    #: candidates (None: everything under ``ratio`` is "both", the default)
    both_ratio: Annotated[float, Field(gt=1)] | None = None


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
    #: the robot the plant really is, where it differs from the robot file (mismatch)
    plant_robot: PlantRobotModel | None = None  # type: ignore[valid-type]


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
