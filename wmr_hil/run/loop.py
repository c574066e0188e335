"""The fixed-rate soft-real-time loop: one scheduler for virtual time and wall clock.

Each tick: the fault layer sets the plant-side channels for the coming interval, the
controller computes the torques from the latest measurement at time ``t``, and the link
(through the fault layer) carries the torques and returns the next measurement. The loop is the only code that reads a
clock, and reads it only through the clock it is given (:mod:`wmr_hil.run.clock`):

- virtual clock (lockstep): tick ``k`` is at ``t = k dt`` exactly, ``dt`` is the period,
  nothing sleeps; deterministic and as fast as the machine allows;
- wall clock: absolute deadlines ``t0 + k period`` on a monotonic ns clock. A late tick
  runs with the *measured* ``dt`` (time since the previous tick); slots whose deadline has
  wholly passed are counted as missed and skipped, never queued (no catch-up burst).

Real-time supervision (wall clock): a link that tells its plant's time (``plant_time_s()``:
the plant's time of the latest measurement, s since the start; a drive's cycle answered, a
node's own plant time) is compared with the wall time every tick; a plant more than
``max_plant_lag_s`` behind (a drive or node stepping slower than the clock) is a stop naming
the lag. A host too slow for the period (more than ``max_missed_fraction`` of a second's
deadlines missed) is a stop too. ``timing`` reports the worst lag and the real-time factor.

Safe stop: the run's end, a stop signal (SIGINT/SIGTERM when ``handle_signals``), the
watchdog (no fresh measurement within ``watchdog_timeout_s`` of wall time, or a
non-finite measurement), the real-time supervision, a link error or any exception: each commands zero torque, shuts
the link down, flushes and closes the recording with the reason, and (except the normal
end) raises, the partial :class:`RunResult` attached as ``exc.result``.
"""

from __future__ import annotations

import math
import sys
from array import array
from dataclasses import dataclass, field
from typing import Any, Callable

from wmr_hil.run.clock import VirtualClock, WallClock
from wmr_hil.control.controllers import Controller
from wmr_hil.exceptions import LinkTimeoutError, PlantError, RunStopped
from wmr_hil.seam.link import Link
from wmr_hil.control.metrics import MetricsAccumulator
from wmr_hil.run.recording import (APPLIED_COLUMNS, COLUMN_INDEX, COLUMNS, COMMANDED_COLUMNS,
                                   MEASURED_COLUMNS, TRUE_COLUMNS, Recorder, column_indices,
                                   estimate_columns)
from wmr_hil.seam.faults import FaultLayer, FaultSpec
from wmr_hil.seam.schedule import PROFILE_FIELDS, Schedule
from wmr_hil.run.stopping import StopSignals

_FINITE = math.isfinite
_PI = math.pi
_TWO_PI = 2.0 * math.pi
# the record's columns that the last row (after a stop) writes afresh
_I_T = COLUMN_INDEX["t_s"]
_I_MEASURED = column_indices(MEASURED_COLUMNS)
_I_ZERO_TORQUES = column_indices(COMMANDED_COLUMNS + APPLIED_COLUMNS)
_I_TRUE = column_indices(TRUE_COLUMNS)


@dataclass
class RunResult:
    controller: str
    link: str
    ticks: int
    t_end_s: float
    completed: bool
    stop_reason: str | None
    metrics: dict[str, Any]
    observer: dict[str, Any]
    timing: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    #: what the plant is, and how the scenario was realised on it (set by the runner)
    plant: dict[str, Any] | None = None
    realisation: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        d = {
            "controller": self.controller, "link": self.link, "ticks": self.ticks,
            "t_end_s": self.t_end_s, "completed": self.completed,
            "stop_reason": self.stop_reason, "metrics": self.metrics,
            "observer": self.observer,
        }
        if self.timing is not None:
            d["timing"] = self.timing
        return d


def _pcts(xs: array, scale: float) -> dict[str, float | None]:
    if not xs:
        return {"p50": None, "p99": None, "max": None}
    s = sorted(xs)
    n = len(s)
    return {"p50": s[n // 2] * scale, "p99": s[min(n - 1, int(0.99 * n))] * scale,
            "max": s[-1] * scale}


def timing_stats(lateness_ns: array, compute_ns: array, ticks: int, missed: int,
                 longest_stall_ns: int, period_ns: int) -> dict[str, Any]:
    """The ``timing`` object of a wall-clock run."""
    slots = ticks + missed
    return {
        "period_us": period_ns / 1e3,
        "ticks": ticks,
        "missed_deadlines": missed,
        "missed_rate": missed / slots if slots else 0.0,
        "lateness_us": _pcts(lateness_ns, 1e-3),
        "compute_us": _pcts(compute_ns, 1e-3),
        "longest_stall_ms": longest_stall_ns / 1e6,
    }


def format_timing(tm: dict[str, Any]) -> str:
    la, co = tm["lateness_us"], tm["compute_us"]

    def f(d):
        return "/".join("-" if d[k] is None else f"{d[k]:.1f}" for k in ("p50", "p99", "max"))

    rt = tm.get("real_time_factor")
    plant = ("" if rt is None else f", plant real-time factor {rt:.4f}, worst plant lag "
             f"{tm['worst_plant_lag_ms']:.1f} ms")
    return (f"timing: {tm['ticks']} ticks at {1e6 / tm['period_us']:.0f} Hz, "
            f"lateness p50/p99/max {f(la)} us, compute p50/p99/max {f(co)} us, "
            f"missed {tm['missed_deadlines']} ({100 * tm['missed_rate']:.3f} %), "
            f"longest stall {tm['longest_stall_ms']:.2f} ms{plant}")


def as_fault_layer(link: Link, faults: Any, dt_s: float, robot: Any = None) -> FaultLayer:
    """Wrap ``link`` in a fault layer; ``faults`` is a FaultLayer, a list of FaultSpec, or
    a plant-channel :class:`~wmr_hil.seam.schedule.Schedule` (each entry a plant fault)."""
    if isinstance(faults, FaultLayer):
        return faults
    if isinstance(faults, Schedule):
        faults = [FaultSpec(e.channel, "plant", **{n: getattr(e, n) for n in PROFILE_FIELDS})
                  for e in faults.entries]
    return FaultLayer(link, faults or [], dt_s, robot)


def run_loop(link: Link, controller: Controller, faults: Any, dt_s: float,
             duration_s: float, metrics: MetricsAccumulator, recorder: Recorder | None = None,
             *, clock: Any = None, watchdog_timeout_s: float = 0.1,
             on_tick: Callable[[int, float], None] | None = None, telemetry: Any = None,
             handle_signals: bool = False, isolator: Any = None,
             stop: StopSignals | None = None, max_plant_lag_s: float | None = 0.2,
             max_missed_fraction: float | None = None) -> RunResult:
    """Run ``duration_s`` at period ``dt_s`` on ``clock`` (default: virtual).

    ``faults``: what the fault layer applies (see :func:`as_fault_layer`). ``stop``: the
    command's :class:`~wmr_hil.run.stopping.StopSignals` (else ``handle_signals`` installs one
    for this run). Whatever ends the run, zero torque is commanded and, with a recorder,
    written as the recording's last row (at the time of the last measurement).
    ``max_plant_lag_s``, ``max_missed_fraction``: the wall clock's real-time supervision
    (module docstring); None switches either off (the host check is off unless asked for:
    ``wmr-hil run --realtime`` asks for 0.5)."""
    if not (dt_s > 0 and _FINITE(dt_s)):
        raise ValueError(f"dt_s: must be a finite period > 0, got {dt_s!r}")
    for name, v in (("max_plant_lag_s", max_plant_lag_s), ("max_missed_fraction", max_missed_fraction)):
        if v is not None and not (v > 0 and _FINITE(v)):
            raise ValueError(f"{name}: must be a finite number > 0 (or None: off), got {v!r}")
    if clock is None:
        clock = VirtualClock()
    wall = not clock.virtual
    period = int(round(dt_s * 1e9))
    n_slots = int(round(duration_s / dt_s))
    try:
        layer = as_fault_layer(link, faults, dt_s, controller.spec.model)
    except BaseException as exc:  # refused at start: nothing ran
        link.shutdown()
        if recorder is not None:
            recorder.close({"completed": False, "ticks": 0, "stop_reason": f"refused: {exc}"})
        raise
    injected = layer.injected
    begin_tick = layer.begin_tick
    inner = controller.inner
    estimates = estimate_columns(controller) if recorder is not None else None
    due = getattr(recorder, "due", None) if wall else None  # the SIGKILL bound (wall)
    watchdog_ns = int(watchdog_timeout_s * 1e9)
    lateness = array("q")
    compute = array("q")
    ticks = missed = longest_stall = 0
    # real-time supervision (wall): the plant's time, a second's window of deadlines
    plant_time = getattr(link, "plant_time_s", None) if wall and max_plant_lag_s is not None else None
    max_lag = max_plant_lag_s if max_plant_lag_s is not None else math.inf
    lag_worst = -math.inf
    plant_t = None
    plant_wall = 0.0
    window = max(1, int(round(1.0 / dt_s)))
    missed_limit = window * max_missed_fraction if max_missed_fraction is not None else math.inf
    window_end = window
    missed_w = 0
    t = 0.0
    completed = False
    stop_reason: str | None = None
    error: BaseException | None = None
    switch = sys.getswitchinterval()
    if wall:  # a spinning loop must still hand the interpreter to bus threads promptly
        sys.setswitchinterval(min(switch, 5e-5))
    m = None
    row = None
    with (stop if stop is not None else StopSignals(handle_signals)) as stop:
        try:
            m = layer.start()
            t_start = clock.now_ns()
            deadline = t_start
            prev_wake = None
            last_fresh = t_start
            last_mt = m.t_s
            slot = 0
            dt = dt_s
            while slot < n_slots:
                if wall:
                    clock.sleep_until(deadline)
                    wake = clock.now_ns()
                    late = wake - deadline
                    if late >= period:  # whole slots passed: count them, skip them
                        skipped = min(late // period, n_slots - slot)
                        missed += skipped
                        missed_w += skipped
                        slot += skipped
                        deadline += skipped * period
                        late -= skipped * period
                        if missed_w > missed_limit:
                            raise RunStopped(
                                f"host too slow for the period: {missed_w} of the last "
                                f"{min(slot, window)} deadlines ({1e3 * dt_s:g} ms) missed "
                                f"(max_missed_fraction = {max_missed_fraction})",
                                t_s=(wake - t_start) * 1e-9)
                        if slot >= n_slots:
                            break
                    t = (wake - t_start) * 1e-9
                    if prev_wake is not None:
                        gap = wake - prev_wake
                        dt = gap * 1e-9
                        if gap > longest_stall:
                            longest_stall = gap
                    prev_wake = wake
                    if due is not None:
                        due(t)
                else:
                    t = slot * dt_s
                if stop.reason is not None:
                    raise RunStopped(stop.reason, t_s=t)
                if on_tick is not None:
                    on_tick(ticks, t)
                begin_tick(t)
                tl, tr = controller.update(m, t, dt)
                ref = controller.ref
                mt = layer.true_measurement  # score the true pose, not what sensors said
                ex = ref.x_m - mt.x_m
                ey = ref.y_m - mt.y_m
                eth = (ref.theta_rad - mt.theta_rad + _PI) % _TWO_PI - _PI  # wrap_pi, inlined
                dv_true = injected.get("v_loss_frac", 0.0) * mt.v_mps
                dw_true = injected.get("omega_loss_frac", 0.0) * mt.omega_radps
                metrics.add(t, ex, ey, eth, controller.dv_hat, controller.dw_hat, dv_true, dw_true)
                if isolator is not None:
                    isolator.add(t, controller.dv_hat, controller.dw_hat, inner.F_v, inner.F_w,
                                 tl, tr, m.wheel_left_radps, m.wheel_right_radps)
                if telemetry is not None:
                    telemetry.tick(ticks, t, m, controller, ex, ey, eth)
                ta, tb = layer.command(tl, tr)
                if recorder is not None:
                    recorder.write(row := (
                        t, ref.x_m, ref.y_m, ref.theta_rad, ref.v_mps, ref.omega_radps,
                        m.x_m, m.y_m, m.theta_rad, m.v_mps, m.omega_radps,
                        m.wheel_left_radps, m.wheel_right_radps,
                        controller.v_cmd, controller.w_cmd, controller.v_ref, controller.w_ref,
                        tl, tr, ta, tb, controller.dv_hat, controller.dw_hat, dv_true, dw_true,
                        inner.F_v, inner.F_w, inner.lyapunov(),
                        mt.x_m, mt.y_m, mt.theta_rad, mt.v_mps, mt.omega_radps,
                        injected.get("delta_mass_kg", 0.0), injected.get("delta_inertia_kgm2", 0.0),
                        injected.get("v_loss_frac", 0.0), injected.get("omega_loss_frac", 0.0),
                        *estimates(),
                    ))
                m = layer.deliver(ta, tb, dt)
                chk = m.x_m + m.y_m + m.theta_rad + m.v_mps + m.omega_radps
                if chk - chk != 0.0:  # one test for any NaN or infinity (or an overflow)
                    raise PlantError(f"plant '{link.name}' returned a non-finite measurement "
                                     f"{tuple(m)}", t_s=t + dt)
                ticks += 1
                slot += 1
                if wall:
                    now = clock.now_ns()
                    if slot >= window_end:
                        window_end = slot + window
                        missed_w = 0
                    if plant_time is not None and (pt := plant_time()) is not None:
                        plant_t = pt
                        plant_wall = (now - t_start) * 1e-9
                        lag = plant_wall - pt
                        if lag > lag_worst:
                            lag_worst = lag
                        if lag > max_lag:
                            raise LinkTimeoutError(
                                f"plant lag: '{link.name}' is {lag * 1e3:.1f} ms behind the wall "
                                f"clock (plant at {pt:.3f} s at wall time {pt + lag:.3f} s, "
                                f"max_plant_lag_s = {max_plant_lag_s} s): the plant (a drive or "
                                f"node stepping slower than the clock) or this host does not keep "
                                f"up; stopping the run")
                    lateness.append(late)
                    compute.append(now - wake)
                    deadline += period
                    # watchdog: judged after an exchange, so a stall of the loop itself
                    # (the host pausing this VM) is not taken for a dead link
                    if m.t_s != last_mt:
                        last_fresh = now
                        last_mt = m.t_s
                    elif now - last_fresh > watchdog_ns:
                        raise LinkTimeoutError(
                            f"watchdog: no fresh measurement from '{link.name}' for "
                            f"{(now - last_fresh) / 1e6:.1f} ms (timeout {watchdog_timeout_s * 1e3:.0f} ms)")
            completed = True
            t = n_slots * dt_s if not wall else t
        except BaseException as exc:  # noqa: BLE001 - every stop is a safe stop
            error = exc
            stop_reason = getattr(exc, "reason", None) or f"{type(exc).__name__}: {exc}"
        finally:
            sys.setswitchinterval(switch)
            timing = (timing_stats(lateness, compute, ticks, missed, longest_stall, period)
                      if wall else None)
            if timing is not None and plant_t is not None:
                timing["real_time_factor"] = plant_t / plant_wall if plant_wall > 0 else None
                timing["worst_plant_lag_ms"] = lag_worst * 1e3
            try:
                shut = False
                try:
                    layer.shutdown()  # commands zero torque, then releases the link
                    shut = True
                finally:
                    _record_stop(layer, recorder, row, m, ticks * dt_s if not wall else
                                 (clock.now_ns() - t_start) * 1e-9 if ticks else 0.0,
                                 stop_reason if shut else f"{stop_reason or 'end'}; the link's "
                                 "shutdown (zero torque) failed")
            finally:
                if isinstance(clock, WallClock):
                    clock.restore()
                result = RunResult(controller.spec.name, link.name, ticks, t, completed,
                                   stop_reason, metrics.controller_metrics(),
                                   metrics.observer_metrics(), timing)
                if isolator is not None:
                    result.observer.update(isolator.report())
                fstats = layer.stats()
                if fstats:
                    result.extra["faults"] = fstats
                if controller.stale_ticks:
                    result.extra["stale_ticks"] = controller.stale_ticks
                if recorder is not None:
                    recorder.close(result.as_dict())
                if telemetry is not None:
                    telemetry.close(result)
    if error is not None:
        try:
            error.result = result  # type: ignore[attr-defined]
        except AttributeError:
            pass
        raise error
    return result


def _record_stop(layer: FaultLayer, recorder: Recorder | None, row: tuple | None,
                 m: Any, t_s: float, reason: str | None) -> None:
    """The recording's last row: the zero torque the link's shutdown commanded (past the
    fault layer's actuator faults: the safe state is not faulted), at the time of the
    latest measurement; the controller's columns as at the last tick."""
    if recorder is None or m is None:
        return
    mt = layer.true_measurement or m
    # stopped before the first tick: the start state, nothing commanded
    out = list(row) if row is not None else [0.0] * len(COLUMNS)
    out[_I_T] = t_s
    for i, v in zip(_I_MEASURED, (m.x_m, m.y_m, m.theta_rad, m.v_mps, m.omega_radps,
                                  m.wheel_left_radps, m.wheel_right_radps)):
        out[i] = v
    for i in _I_ZERO_TORQUES:
        out[i] = 0.0
    for i, v in zip(_I_TRUE, (mt.x_m, mt.y_m, mt.theta_rad, mt.v_mps, mt.omega_radps)):
        out[i] = v
    try:
        recorder.write(tuple(out))
        recorder.mark_final(reason or "end")
    except Exception as exc:  # noqa: BLE001 - a full disk must not keep the link up
        recorder.failure = f"last row not written: {type(exc).__name__}: {exc}"


def run_lockstep(link: Link, controller: Controller, schedule: Any, dt_s: float,
                 duration_s: float, metrics: MetricsAccumulator,
                 recorder: Recorder | None = None, **kw: Any) -> RunResult:
    """Virtual time: deterministic, as fast as the machine allows."""
    return run_loop(link, controller, schedule, dt_s, duration_s, metrics, recorder, **kw)


def run_realtime(link: Link, controller: Controller, schedule: Any, dt_s: float,
                 duration_s: float, metrics: MetricsAccumulator,
                 recorder: Recorder | None = None, *, clock: Any = None,
                 handle_signals: bool = True, **kw: Any) -> RunResult:
    """Wall clock: absolute deadlines, timing statistics in ``result.timing``."""
    return run_loop(link, controller, schedule, dt_s, duration_s, metrics, recorder,
                    clock=clock if clock is not None else WallClock(),
                    handle_signals=handle_signals, **kw)
