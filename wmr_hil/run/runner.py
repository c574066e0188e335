"""Build a run from a scenario: link, controller, faults, metrics, recorder."""

from __future__ import annotations

import contextlib
import datetime as _dt
from pathlib import Path
from typing import Any, Callable

from wmr_hil import __version__
from wmr_hil.config.scenario import Scenario

from wmr_hil.exceptions import WmrHilError
from wmr_hil.seam.faults import FaultLayer
from wmr_hil.seam.link import Link, make_link
from wmr_hil.run.clock import WallClock
from wmr_hil.run.loop import RunResult, run_loop
from wmr_hil.control.metrics import MetricsAccumulator
from wmr_hil.run.recording import FORMATS, Recorder, recording_name
from wmr_hil.run.sensing import (DETECTION_KEYS, build_controller, check_controller, check_plant,
                          default_controllers,
                          detection_result, estimator_meta, oracle_ratios, plant_robot,
                          record_calibration, sensor_model)
from wmr_hil.seam.plant_robot import WheelRadii
from wmr_hil.run.stopping import StopSignals


def build_metrics(sc: Scenario) -> MetricsAccumulator:
    ev = sc.model.evaluation
    return MetricsAccumulator(sc.eval_start_s, sc.eval_end_s, sc.fault_onset_s,
                              ev.detect_dv_mps, ev.detect_domega_radps, ev.observer_settle_s,
                              ev.detect_margin)


def run_scenario(sc: Scenario, controller: str = "ftc", plant: str = "reference",
                 plant_options: dict[str, Any] | None = None, record_dir: str | Path | None = None,
                 duration_s: float | None = None, realtime: bool = False,
                 clock: Any = None, link_factory: Callable[..., Link] = make_link,
                 record_format: str = "csv", **loop_options: Any) -> RunResult:
    """Run one controller on one plant link: virtual time, or the wall clock with
    ``realtime`` (a :class:`~wmr_hil.run.clock.WallClock` unless ``clock`` is given).

    ``record_format``: ``csv``, ``mcap`` or ``both`` (with ``record_dir``).
    ``link_factory(plant, **kwargs)`` makes the link (default :func:`~wmr_hil.seam.link.make_link`;
    a caller that keeps plant instances between runs passes its own).

    ``stop`` (in ``loop_options``): the command's StopSignals; a signal while the link is
    being set up raises RunStopped at once, during the run it stops the loop safely."""
    stop: StopSignals | None = loop_options.get("stop")
    built = None
    try:
        with stop.interruptible() if stop is not None else contextlib.nullcontext():
            built = _set_up(sc, controller, plant, plant_options, record_dir, duration_s,
                            realtime, clock, loop_options, link_factory, record_format)
    except BaseException as exc:
        if built is not None:  # stopped between the set-up and the loop
            _release(built[0], built[2], exc)
        raise
    link, ctrl, recorder, duration, loop_options, layer = built
    plant_info, realisation = layer.describe(), layer.realisation.as_dict()
    try:
        res = run_loop(link, ctrl, layer, sc.dt_s, duration, build_metrics(sc),
                       recorder=recorder, **loop_options)
    except WmrHilError as exc:
        res = getattr(exc, "result", None)
        if res is not None:
            res.plant, res.realisation = plant_info, realisation
            detection_result(sc, ctrl, res)
        raise
    res.plant, res.realisation = plant_info, realisation
    detection_result(sc, ctrl, res)
    record_calibration(recorder, res.observer)
    return res


def _set_up(sc: Scenario, controller: str, plant: str, plant_options: dict[str, Any] | None,
            record_dir: str | Path | None, duration_s: float | None, realtime: bool,
            clock: Any, loop_options: dict[str, Any], link_factory: Callable[..., Link] = make_link,
            record_format: str = "csv"):
    spec = sc.controller(controller)
    duration = sc.duration_s if duration_s is None else duration_s
    opts = dict(plant_options or {})
    if realtime:
        opts.setdefault("mode", "wall")
        loop_options.setdefault("handle_signals", True)
        if clock is None:
            clock = WallClock()
    check_controller(sc, spec)
    iso = None
    if spec.observer or spec.model_free:
        from wmr_hil.sensing.isolation import Isolator
        cfg = sc.isolation
        iso = Isolator(spec.model, sc.eval_start_s, cfg.wheel_threshold_radps,
                       cfg.torque_threshold_nm, cfg.hold_s, cfg.ratio, cfg.torque_rel_threshold,
                       cfg.friction_rel_threshold, cfg.both_ratio)
    loop_options.setdefault("isolator", iso)
    link = link_factory(plant, robot=plant_robot(sc), initial=sc.initial, dt_s=sc.dt_s,
                        rk4_step_s=sc.rk4_step_s, **opts)
    try:  # the scenario realised on this plant (native, emulated, or refused: exit 2)
        check_plant(sc, link, plant)
        pr = getattr(sc, "plant_robot", None)
        scales = pr.scales(sc.robot) if pr is not None else None
        if scales is not None:  # wheels of other radii than the model's, at the seam
            link = WheelRadii(link, *scales)
        layer = FaultLayer(link, sc.faults, sc.dt_s, spec.model, scenario=sc.name,
                           sensors=sensor_model(sc, spec))
    except BaseException as exc:
        _release(link, None, exc)
        raise
    ctrl = build_controller(sc, spec, layer)
    recorder = None
    meta: dict[str, Any] = {}
    live = loop_options.pop("live", None)  # a LiveView (wmr_hil.run.live): rows to a viewer
    if record_dir is not None:
        meta = {
            "wmr_hil_version": __version__,
            "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "scenario": sc.as_dict(),
            "controller": {"name": spec.name, "model_free": spec.model_free,
                           "observer": spec.observer, "k1": spec.k1, "k2": spec.k2,
                           "lookahead_m": spec.lookahead_m, "gains": spec.gains,
                           "k_fo": spec.k_fo, "estimator_window_s": spec.estimator_window_s,
                           "v_max_mps": spec.v_max_mps, "omega_max_radps": spec.omega_max_radps},
            "sensors": sc.sensors.as_dict(),
            "estimator": estimator_meta(sc, ctrl),
            "plant": {**layer.describe(), "link": plant, "options": {k: str(v) for k, v in opts.items()}},
            "realisation": layer.realisation.as_dict(),
            "dt_s": sc.dt_s, "duration_s": duration,
            "run": {"realtime": realtime, "clock": type(clock).__name__ if clock else "VirtualClock",
                    **{k: v for k, v in loop_options.items()
                       if isinstance(v, (int, float, str, bool)) or v is None}},
        }
    try:
        if record_dir is not None:
            recorder = Recorder(record_dir, recording_name(sc.name, controller, plant), meta,
                                formats=FORMATS.get(record_format, (record_format,)),
                                dt_s=sc.dt_s)
        if live is not None:
            from wmr_hil.run.live import attach
            recorder = attach(live, recorder)
        return link, ctrl, recorder, duration, dict(loop_options, clock=clock), layer
    except BaseException as exc:
        _release(link, recorder, exc)  # a link (a node, an FMU instance) is never left behind
        raise


def _release(link: Any, recorder: Recorder | None, exc: BaseException) -> None:
    try:
        link.shutdown()
    finally:
        if recorder is not None:
            recorder.close({"completed": False, "ticks": 0, "stop_reason": f"refused: {exc}"})


def compare(sc: Scenario, controllers: tuple[str, ...] | None = None,
            plant: str = "reference", plant_options: dict[str, Any] | None = None,
            record_dir: str | Path | None = None, stop: StopSignals | None = None,
            record_format: str = "csv") -> dict[str, Any]:
    """Run several controllers on one scenario -> the ``compare`` JSON document.

    A run that stops (a bus-off, a dead drive) is reported with ``completed: false`` and
    its reason; the metrics are those up to the stop. A stop signal (``stop``) ends the
    run under way safely and runs no more: ``out["stopped"]`` holds the reason and the
    controllers not run are left out."""
    if controllers is None:  # the paper's three, the oracle (and the sensing variants)
        controllers = default_controllers(sc)
    out: dict[str, Any] = {"scenario": sc.name, "plant": plant, "plant_info": None,
                           "realisation": None, "controllers": {}, "observer": None,
                           "expect_stop": sc.model.evaluation.expect_stop}
    for name in controllers:
        if stop is not None and stop.reason is not None:
            out["stopped"] = stop.reason
            break
        try:
            opts = plant_options
            if opts and opts.get("log_file"):  # one frame log per run
                lf = Path(opts["log_file"])
                opts = dict(opts, log_file=lf.with_name(f"{lf.stem}_{sc.name}_{name}{lf.suffix}"))
            res = run_scenario(sc, name, plant, opts, record_dir, stop=stop,
                               record_format=record_format)
        except WmrHilError as exc:
            res = getattr(exc, "result", None)
            if res is None:  # refused at start: nothing ran
                if stop is not None and stop.reason is not None:
                    out["stopped"] = stop.reason
                    break
                raise
        out["plant_info"], out["realisation"] = res.plant, res.realisation
        out["controllers"][name] = dict(res.metrics, completed=res.completed, ticks=res.ticks,
                                        stop_reason=res.stop_reason, **res.extra)
        obs = dict(res.observer, controller=name)
        c = out["controllers"][name]
        for k in DETECTION_KEYS:  # None for a controller that does not detect
            c[k] = obs.get(k) if obs.get("detecting") else None
        c["detection_time_s"] = c["fault_detection_time_s"]
        c["on_estimator"] = obs.get("on_estimator")
        c["isolation_channel"] = obs.get("isolation_channel")
        c["isolation_time_s"] = obs.get("isolation_time_s")
        c["isolation_candidates"] = obs.get("isolation_candidates")
        if obs.get("detecting") and (out["observer"] is None or name == "ftc"):
            out["observer"] = obs
    if out["observer"] is None:
        out["observer"] = {"fault_onset_s": sc.fault_onset_s, "fault_detection_time_s": None,
                           "rmse_dv_estimate_mps": None, "rmse_domega_estimate_radps": None}
    out["sensors"] = sc.sensors.describe()
    pr = getattr(sc, "plant_robot", None)
    if pr is not None:
        out["plant_robot"] = pr.as_dict(sc.robot)
    oracle_ratios(out, sc.fault_onset_s is not None)
    return out
