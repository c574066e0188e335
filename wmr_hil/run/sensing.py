"""The runner's part of real sensing: which controller runs on the estimator, the sensor
model in the fault layer, the oracle's truth handle, and the detection report."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from wmr_hil.control.controllers import Controller, ControllerSpec
from wmr_hil.sensing.detection import (detection_report, fault_windows, min_detectable_wheel_bias,
                        tail_report)
from wmr_hil.exceptions import ConfigError, LinkConfigError
from wmr_hil.sensing.fused import FusedController, make_fused
from wmr_hil.control.oracle import TruthHandle
from wmr_hil.seam.link import Link
from wmr_hil.sensing.sensors import SensorModel

#: what ``compare`` runs by default: the paper's three and the oracle (the floor every
#: controller is measured against) ...
DEFAULT_IDEAL = ("pid", "ipid", "ftc", "oracle")
#: ... and with real sensing the noise-robust variants too
DEFAULT_SENSING = ("pid", "ipid", "ftc", "ftc_obs", "ftc_ekf", "oracle")


def default_controllers(sc: Any) -> tuple[str, ...]:
    names = DEFAULT_IDEAL if sc.sensors.ideal else DEFAULT_SENSING
    return tuple(n for n in names if n in sc.controllers)


def uses_estimator(sc: Any, spec: ControllerSpec) -> bool:
    """Real sensing puts every controller on the estimator (the same estimated pose for
    all); with ideal sensing only those that need it (fault states) run on it."""
    return not sc.sensors.ideal or spec.source == "estimator"


def check_controller(sc: Any, spec: ControllerSpec) -> None:
    """Refuse at start a controller this scenario's estimator cannot serve."""
    if spec.source == "estimator" and not sc.estimator.fault_states:
        raise ConfigError(f"controller '{spec.name}': fault_estimate = \"estimator\" needs the "
                          "estimator's fault states, but the scenario sets [estimator] "
                          "fault_states = false", source=sc.path.name)


#: robot parameters that are the plant's physics: a plant must realise them itself
PLANT_PHYSICS = ("wheel_viscous_friction_nms", "wheel_coulomb_friction_nm",
                 "coulomb_smoothing_radps", "motor_time_constant_s")


def plant_robot(sc: Any) -> Any:
    """The robot the plant is given: the scenario's [plant_robot] (its wheel radius the
    model's: the wheels' own radii are the seam's WheelRadii), else the robot file."""
    pr = getattr(sc, "plant_robot", None)
    return sc.robot if pr is None else pr.robot


def check_plant(sc: Any, link: Link, plant: str) -> None:
    """Refuse (exit 2) a robot with friction or motor lag on an FMU whose mapping does not
    set them: that plant would silently run without (another robot than the file says);
    likewise a [plant_robot] field the FMU's mapping does not set."""
    params = link.parameters()
    if params is None:  # the reference plant and the bus nodes take the robot whole
        return
    rb = plant_robot(sc)
    pr = getattr(sc, "plant_robot", None)
    if pr is not None:
        unset = [k for k in pr.differences(sc.robot)
                 if not k.startswith("wheel_radius_") and k not in params.robot_fields]
        if unset:
            raise LinkConfigError(
                f"plant_robot: {', '.join(f'{k} = {getattr(rb, k)!r}' for k in unset)} "
                f"cannot be given to plant '{plant}': {params.source} maps no FMU parameter "
                f"from {', '.join('robot.' + k for k in unset)}; map them under [parameters], "
                "or run the mismatch on the reference plant (wheel radii work on every plant)")
    if rb.frictionless:
        return
    missing = [f for f in PLANT_PHYSICS if f not in params.robot_fields
               and (f != "coulomb_smoothing_radps" or rb.wheel_coulomb_friction_nm != 0.0)
               and getattr(rb, f) != 0.0]
    if missing:
        raise LinkConfigError(
            f"robot: {', '.join(f'{f} = {getattr(rb, f)!r}' for f in missing)} "
            f"({sc.robot_path}) not realised by plant '{plant}': {params.source} maps no FMU parameter "
            f"from {', '.join('robot.' + f for f in missing)}; map them under [parameters], "
            "or use a robot file without friction and motor lag (configs/robot.toml)")


def sensor_model(sc: Any, spec: ControllerSpec) -> SensorModel | None:
    """The scenario's sensors between the plant and the controller (None: ideal)."""
    return None if sc.sensors.ideal else SensorModel(sc.sensors, spec.model, sc.dt_s)


def build_controller(sc: Any, spec: ControllerSpec, layer: Any) -> Controller:
    """The paper's controller on the measurement (ideal sensing), or the fused one on the
    estimator. Only the oracle is handed the truth, and only through the layer's handle."""
    truth = TruthHandle(layer, plant_robot(sc)) if spec.source == "truth" else None
    if spec.source == "truth" and sc.sensors.ideal:
        return FusedController(spec, sc.trajectory, sc.dt_s, None, None, truth)
    if not uses_estimator(sc, spec):
        return Controller(spec, sc.trajectory, sc.dt_s)
    return make_fused(spec, sc.trajectory, sc.dt_s, sc.estimator, sc.sensors, sc.initial, truth,
                      getattr(sc, "sensors_assumed", None))


def estimator_meta(sc: Any, ctrl: Any) -> dict[str, Any] | None:
    if getattr(ctrl, "est", None) is None:
        return None
    det = ctrl.detector
    return {**asdict(sc.estimator),
            "calibration": det.cal.as_dict() if det is not None else None}


def detection_result(sc: Any, ctrl: Any, res: Any) -> None:
    """Add the detection report of a detecting controller to ``res.observer``.

    The statistical detector (fused controllers that estimate faults) is scored against
    the scenario's fault windows; the paper's controller on ideal sensing keeps its
    threshold detection (the metrics' first crossing, with false alarms counted before
    the onset)."""
    obs = res.observer
    spec = ctrl.spec
    detecting = spec.source in ("observer", "estimator")
    obs["detecting"] = detecting
    obs["on_estimator"] = getattr(ctrl, "est", None) is not None
    obs["detector"] = None
    if not detecting:
        for k in ("fault_detection_time_s", "detection_delay_s", "false_alarms_per_hour",
                  "missed_detections", "false_alarms_before_evaluation",
                  "fault_mode_without_fault_s"):
            obs[k] = None
        return
    det = getattr(ctrl, "detector", None)
    if det is not None:
        rep = detection_report(det.episodes, fault_windows(sc.fault_list), sc.eval_start_s,
                               res.t_end_s, modes=det.modes)
        obs.update(rep)
        obs["detector"] = "chi2"
        obs["detected_by"] = next((e[2] for e in det.episodes
                                   if rep["fault_detection_time_s"] is not None
                                   and e[0] == rep["fault_detection_time_s"]), None)
        obs["calibration"] = det.cal.as_dict()
        obs["statistics"] = tail_report(det)
        est = ctrl.est
        obs["estimator_counts"] = {"poses": est.n_pose, "gyro": est.n_gyro,
                                   "poses_rejected": est.n_rejected,
                                   "poses_too_old": est.n_too_old}
        if hasattr(est, "calibration_report"):
            obs["odometry_calibration"] = calibration_result(sc, est)
        gyro_thr = det.cal.threshold.get("gyro")
        obs["encoder_bias_detectable_radps"] = (
            min_detectable_wheel_bias(gyro_thr, est.gyro_S, est.r, est.R)
            if gyro_thr is not None and est.gyro_S is not None else None)
    else:
        obs["detector"] = "threshold"
    if obs.get("fault_detection_time_s") is not None:
        iso = obs.get("isolation_channel")
        # unsure (ambiguous): the run keeps the fault type of the detection
        velocity = iso is None or iso.startswith(("both wheel speeds", "ambiguous"))
        # a fault that is not a velocity loss is reported as what the isolator says
        obs["detected_as"] = "velocity loss (Δv, Δω)" if velocity else iso
    else:
        obs["detected_as"] = None


#: how close a calibration estimate must stay to the plant's value to count as converged
CALIBRATION_TOLERANCE = 0.002


def calibration_result(sc: Any, est: Any) -> dict[str, Any]:
    """The estimator's odometry calibration against the plant's robot (the scoring side
    knows the truth; the estimator never sees it): each estimate's error, and the time
    after which it stays within CALIBRATION_TOLERANCE (None: not by the end), also for
    the two combinations a constant-curvature path observes (v and omega at the run's
    mean wheel speeds)."""
    rep = est.calibration_report(max_rows=10 ** 9)
    pr = getattr(sc, "plant_robot", None)
    rb = plant_robot(sc)
    true = {"wheel_radius_left_m": pr.wheel_radius_left_m if pr else rb.wheel_radius_m,
            "wheel_radius_right_m": pr.wheel_radius_right_m if pr else rb.wheel_radius_m,
            "half_track_m": rb.half_track_m}
    cols = rep["trace_columns"]
    rows = rep["trace"]
    ul, ur = rep["mean_rim_speeds_mps"] or (1.0, 1.0)
    r, R = est.r, est.R

    def combos(rl: float, rr: float, hr: float) -> tuple[float, float]:
        # v and omega for model rim speeds ul, ur (u = r w): wheels rl, rr, half track hr
        return (rl * ul + rr * ur) / (2 * r), (rl * ul - rr * ur) / (2 * r * hr)

    tv, tw = combos(true["wheel_radius_left_m"], true["wheel_radius_right_m"], true["half_track_m"])
    errors: dict[str, list[float]] = {k: [] for k in (*true, "v_scale", "omega_scale")}
    for row in rows:
        d = dict(zip(cols, row))
        for k, v in true.items():
            errors[k].append(abs(d[k] / v - 1.0))
        ev, ew = combos(d["wheel_radius_left_m"], d["wheel_radius_right_m"], d["half_track_m"])
        errors["v_scale"].append(abs(ev / tv - 1.0) if tv else 0.0)
        errors["omega_scale"].append(abs(ew / tw - 1.0) if tw else 0.0)
    conv = {}
    for k, errs in errors.items():
        t_in = None
        for row, e in zip(rows, errs):
            if e > CALIBRATION_TOLERANCE:
                t_in = None
            elif t_in is None:
                t_in = row[0]
        conv[k] = {"final_error_frac": errs[-1] if errs else None, "converged_s": t_in}
    rep = est.calibration_report()
    return {**rep, "plant": true, "tolerance_frac": CALIBRATION_TOLERANCE, "convergence": conv}


def record_calibration(recorder: Any, obs: dict[str, Any]) -> None:
    """Beside a recording (``DIR/<name>.csv``): the calibration trace as
    ``DIR/<name>.calibration.csv`` (one row per second, the estimates and their sigmas)."""
    cal = obs.get("odometry_calibration")
    if recorder is None or cal is None:
        return
    import csv
    path = recorder.csv_path.with_name(f"{recorder.name}.calibration.csv")
    with open(path, "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f)
        w.writerow(cal["trace_columns"])
        w.writerows(cal["trace"])
    cal["recording"] = path.name


#: per detecting controller in the ``compare`` JSON (None for the others)
DETECTION_KEYS = ("fault_detection_time_s", "detection_delay_s", "false_alarms_per_hour",
                  "missed_detections", "detected_as", "false_alarms",
                  "false_alarms_before_evaluation", "fault_mode_without_fault_s")


def oracle_ratios(doc: dict[str, Any], after_fault: bool) -> None:
    """Each controller's tracking error over the oracle's (after the fault if any)."""
    cs = doc["controllers"]
    key = "rmse_position_after_fault_m" if after_fault else "rmse_position_m"
    ref = cs.get("oracle", {}).get(key)
    doc["ratio_to_oracle_of"] = key if ref else None
    for c in cs.values():
        v = c.get(key)
        c["ratio_to_oracle"] = (v / ref) if (ref and v is not None) else None
