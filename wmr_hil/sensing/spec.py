"""The ``[sensors]`` and ``[estimator]`` tables of a scenario -> SensorSpec, EstimatorSpec.

```toml
[sensors]
preset = "lidar"          # ideal | mocap | lidar | odometry_only (wmr_hil.sensing.sensors.PRESETS)
seed = 7                  # optional; default: scenario seed * 1000 + 500

[sensors.pose]            # optional: overrides fields of the preset's pose source
latency_s = 0.05          # rate_hz, latency_s, sigma_xy_m, sigma_theta_rad,
                          # outlier_probability, outlier_sigma_m, outlier_sigma_theta_rad
# enabled = false         # no pose source at all (odometry only)

[sensors.encoders]        # counts_per_rev (0: ideal), noise_counts
[sensors.gyro]            # rate_hz, sigma_radps, bias_radps; enabled = false: no gyro

[sensors.model]           # optional: what the estimator and detector assume (the datasheet):
[sensors.model.pose]      # the preset's values, these tables override them; may differ
sigma_xy_m = 0.01         # from the simulated truth above. Absent: the truth (matched).

[estimator]               # any field of wmr_hil.sensing.estimator.EstimatorSpec, e.g.
false_alarms_per_hour = 0.01
```

Without ``preset`` the sensors start from nothing (no pose, ideal encoders, no gyro) and
the tables say what there is. ``preset = "ideal"`` takes no sub-tables: it is today's
perfect sensing (the true state every tick), bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Annotated, Any

from dataclasses import MISSING

from pydantic import BaseModel, ConfigDict, Field

from wmr_hil.sensing.sensors import PRESETS, EncoderSpec, GyroSpec, PoseSourceSpec, SensorSpec

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Prob = Annotated[float, Field(ge=0, le=1)]


@dataclass(frozen=True)
class EstimatorSpec:
    """Settings of the estimator ([estimator] in a scenario). Noise densities per second."""

    #: estimate Delta_v, Delta_omega as augmented states (else they stay 0)
    fault_states: bool = True
    q_xy_m2ps: float = 1e-10
    q_theta_rad2ps: float = 1e-10
    #: fault states, nominal mode (no fault declared): they may drift, slowly
    q_dv_m2ps3: float = 0.0
    q_dw_rad2ps3: float = 0.0
    #: white noise on the rate of dv [(m/s^2)^2/s] (0: dv is a plain random walk)
    q_dv_rate_m2ps5: float = 0.0
    #: fault states once a fault is declared (the detector's alarm): agile
    q_dv_fault_m2ps3: float = 0.05
    q_dw_fault_rad2ps3: float = 0.005
    q_dv_rate_fault_m2ps5: float = 1.0
    #: without fault states the only way to follow a fault is process noise on the pose:
    #: once declared, x and y and theta take these (fault_states = false only)
    q_xy_fault_m2ps: float = 0.1
    q_theta_fault_rad2ps: float = 1e-2
    #: on declaring a fault the fault states' sigmas are raised to at least these
    dv_sigma_fault_mps: float = 0.2
    dw_sigma_fault_radps: float = 0.05
    dv_rate_sigma_fault_mps2: float = 0.5
    #: back to nominal once the fault states' Wald statistic (2 dof) has stayed below
    #: ``release_chi2`` for ``release_s``
    release_chi2: float = 2.0
    release_s: float = 2.0
    q_bias_rad2ps3: float = 1e-8
    #: prior sigma of the gyro bias
    bias_sigma0_radps: float = 0.01
    #: prior sigma of the fault states
    dv_sigma0_mps: float = 0.01
    dw_sigma0_radps: float = 0.005
    #: pose sigmas assumed when the pose is the ideal true state (every tick)
    ideal_sigma_xy_m: float = 3e-5
    ideal_sigma_theta_rad: float = 3e-5
    #: a pose whose innovation's chi^2 (3 dof) exceeds this is set aside as an outlier,
    #: unless ``gate_max_rejects`` in a row were: then it is fused (a real jump)
    gate_chi2: float = 40.0
    gate_max_rejects: int = 3
    #: how much history is kept for replay [s] (must exceed the pose latency)
    history_s: float = 0.25
    #: detection: target false-alarm rate of the statistical test [per hour]
    false_alarms_per_hour: float = 0.01
    #: innovation-based noise adaptation (issue 24): the pose's and the gyro's measurement
    #: variances are scaled by a factor that follows their NIS (an exponential average
    #: over ``adapt_window_s``), so a datasheet sigma off by 2x is learnt; while the first
    #: window lasts the detector's thresholds allow ``noise_margin`` times the sigma
    adaptive_noise: bool = False
    adapt_window_s: float = 10.0
    noise_margin: float = 2.0
    #: the detector budgets for pose outliers at no less than this rate, whatever the
    #: sensor model says (a scan matcher's occasional wrong match)
    outlier_probability_floor: float = 0.0
    #: online odometry calibration (wmr_hil/sensing/calibration.py): the wheel radii and
    #: the track as states, prior sigma as a fraction of the robot file's values
    calibrate: bool = False
    calib_radius_sigma_frac: float = 0.03
    calib_track_sigma_frac: float = 0.03
    #: how fast they may drift [fraction^2 / s] (0: constants)
    q_calib_frac2ps: float = 0.0


def _strict() -> ConfigDict:
    """The same as :data:`wmr_hil.config.scenario.STRICT` (which imports this module)."""
    return ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, strict=True)


def _overrides_of(dc: type, name: str, limits: dict[str, Any], enabled: bool) -> Any:
    """The table that overrides fields of the dataclass ``dc``: each of its fields, in
    order, optional (None: the preset's value), of the type ``limits`` gives it (default:
    a non-negative float); ``enabled = false`` switches the source off where it may be."""
    unknown = set(limits) - {f.name for f in fields(dc)}
    if unknown:
        raise TypeError(f"{name}: limits for fields that {dc.__name__} does not have: {sorted(unknown)}")
    from pydantic import create_model
    extra: dict[str, Any] = {"enabled": (bool, True)} if enabled else {}
    return create_model(name, __config__=_strict(), **extra,
                        **{f.name: (limits.get(f.name, NonNeg) | None, None) for f in fields(dc)})


#: [sensors.pose], [sensors.encoders], [sensors.gyro]: the fields of their specs
PoseModel = _overrides_of(PoseSourceSpec, "PoseModel",
                          {"rate_hz": Pos, "outlier_probability": Prob}, enabled=True)
EncodersModel = _overrides_of(EncoderSpec, "EncodersModel",
                              {"counts_per_rev": Annotated[int, Field(ge=0, le=2 ** 40)]},
                              enabled=False)
GyroModel = _overrides_of(GyroSpec, "GyroModel", {"rate_hz": Pos, "bias_radps": float},
                          enabled=True)


class AssumedModel(BaseModel):
    """[sensors.model]: the sensor model the estimator and the detector are given."""
    model_config = _strict()
    pose: PoseModel | None = None
    encoders: EncodersModel | None = None
    gyro: GyroModel | None = None


class SensorsModel(BaseModel):
    model_config = _strict()
    preset: str | None = None
    seed: int | None = None
    pose: PoseModel | None = None
    encoders: EncodersModel | None = None
    gyro: GyroModel | None = None
    model: AssumedModel | None = None


def _est_fields() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in fields(EstimatorSpec):
        if f.type in ("bool", bool):
            out[f.name] = (bool | None, None)
        elif f.type in ("int", int):
            out[f.name] = (Annotated[int, Field(ge=0)] | None, None)
        else:
            out[f.name] = (NonNeg | None, None)
    return out


def _estimator_model():
    from pydantic import create_model
    return create_model("EstimatorModel", __config__=_strict(), **_est_fields())


EstimatorModel = _estimator_model()


def _over(base: Any, model: BaseModel | None, cls: type, where: str, problems: list[str]) -> Any:
    """``base`` (a dataclass or None) with the fields the table sets."""
    if model is None:
        return base
    given = {k: v for k, v in model.model_dump().items() if v is not None and k != "enabled"}
    if base is None:
        need = [f.name for f in fields(cls)
                if f.default is MISSING and f.default_factory is MISSING and f.name not in given]
        if need:
            problems.append(f"{where}: needs {', '.join(need)} (no preset gives one), missing")
            return None
        return cls(**given)
    return replace(base, **given)


def sensor_spec(model: SensorsModel | None, default_seed: int) -> tuple[SensorSpec, list[str]]:
    """The scenario's sensors (``ideal`` without a table) and the problems found."""
    problems: list[str] = []
    if model is None:
        return PRESETS["ideal"].with_seed(default_seed), problems
    if model.preset is not None and model.preset not in PRESETS:
        problems.append(f"sensors.preset: unknown '{model.preset}'; expected one of "
                        f"{', '.join(PRESETS)}")
        return PRESETS["ideal"], problems
    seed = default_seed if model.seed is None else model.seed
    base = PRESETS[model.preset] if model.preset else SensorSpec("custom", ideal=False)
    if base.ideal:
        extra = [k for k in ("pose", "encoders", "gyro") if getattr(model, k) is not None]
        if extra:
            problems.append(f"sensors.{extra[0]}: preset 'ideal' is the true state every tick "
                            "and takes no sensor tables; use another preset or none")
        return base.with_seed(seed), problems
    pose, enc, gyro = _overlay(base, model, "sensors", problems)
    name = base.name if not any(getattr(model, k) for k in ("pose", "encoders", "gyro")) \
        else f"{base.name}+custom" if model.preset else "custom"
    spec = SensorSpec(name, pose, enc if enc is not None else EncoderSpec(), gyro, seed,
                      ideal=False)
    return spec, problems


def _overlay(base: SensorSpec, tables: Any, prefix: str, problems: list[str]) -> tuple:
    """(pose, encoders, gyro): ``base``'s, each overridden by its table in ``tables`` (a
    ``[pose]`` or ``[gyro]`` with ``enabled = false`` removes that sensor); problems named
    under ``prefix``."""
    pose = base.pose
    if tables.pose is not None and not tables.pose.enabled:
        pose = None
    else:
        pose = _over(pose, tables.pose, PoseSourceSpec, f"{prefix}.pose", problems)
    enc = _over(base.encoders, tables.encoders, EncoderSpec, f"{prefix}.encoders", problems)
    gyro = base.gyro
    if tables.gyro is not None and not tables.gyro.enabled:
        gyro = None
    else:
        gyro = _over(gyro, tables.gyro, GyroSpec, f"{prefix}.gyro", problems)
    return pose, enc, gyro


def assumed_spec(model: SensorsModel | None, truth: SensorSpec) -> tuple[SensorSpec, list[str]]:
    """The sensor model the estimator and detector use: without [sensors.model] the
    simulated sensors themselves (matched, as before); with it, the preset's datasheet
    values (not the scenario's overrides of the truth) with the table's overrides."""
    problems: list[str] = []
    if model is None or model.model is None or truth.ideal:
        if model is not None and model.model is not None:
            problems.append("sensors.model: ideal sensing has no sensor model to assume")
        return truth, problems
    m = model.model
    sheet = PRESETS.get(model.preset) if model.preset else None
    if sheet is None:
        sheet = truth
    pose, enc, gyro = _overlay(sheet, m, "sensors.model", problems)
    if (pose is None) != (truth.pose is None) or (gyro is None) != (truth.gyro is None):
        problems.append("sensors.model: must have the same sensors as the robot (a pose "
                        "source and a gyro where [sensors] has them), it differs in what exists")
    return SensorSpec(f"{truth.name} (assumed)", pose, enc if enc is not None else EncoderSpec(),
                      gyro, truth.seed, ideal=False), problems


def estimator_spec(model: BaseModel | None) -> EstimatorSpec:
    if model is None:
        return EstimatorSpec()
    given = {k: v for k, v in model.model_dump().items() if v is not None}
    return replace(EstimatorSpec(), **given)


def check_against_rate(spec: SensorSpec, est: EstimatorSpec, control_rate_hz: float) -> list[str]:
    """Cross checks with the control rate: latency within the replay history, and
    sensors no faster than the loop that reads them."""
    probs = []
    if spec.ideal:
        return probs
    if spec.pose is not None:
        if spec.pose.latency_s >= est.history_s:
            probs.append(f"sensors.pose.latency_s: must be < estimator.history_s "
                         f"({est.history_s} s, the replay history), got {spec.pose.latency_s}")
        if spec.pose.rate_hz > control_rate_hz:
            probs.append(f"sensors.pose.rate_hz: must be <= control_rate_hz ({control_rate_hz}), "
                         f"got {spec.pose.rate_hz}")
    if spec.gyro is not None and spec.gyro.rate_hz > control_rate_hz:
        probs.append(f"sensors.gyro.rate_hz: must be <= control_rate_hz ({control_rate_hz}), "
                     f"got {spec.gyro.rate_hz}")
    if not math.isfinite(est.false_alarms_per_hour) or est.false_alarms_per_hour <= 0:
        probs.append(f"estimator.false_alarms_per_hour: must be > 0, got {est.false_alarms_per_hour}")
    return probs
