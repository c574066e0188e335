"""Statistical fault detection on the estimator's innovations, with a threshold calibrated
from a target false-alarm rate per hour and the sensor model.

Three chi^2 tests, each at the rate its statistic is produced:

- **gyro**: the normalised innovation squared (NIS) of each gyro update, 1 dof;
- **pose**: the NIS of each pose sample, 3 dof (a sample the estimator set aside as an
  outlier counts as exceeding); with outliers in the sensor model it takes ``k`` samples
  in a row over the threshold, ``k`` the least for which outliers alone stay within the
  budget;
- **fault**: the Wald statistic of the fault states, ``[dv dw] P_f^-1 [dv dw]'``, 2 dof,
  after every update: it catches what the augmented filter has absorbed (a slow,
  incipient fault leaves the innovations white but moves the fault states).

Calibration. With the target ``F`` false alarms per hour split evenly over the tests that
exist, a test producing ``n`` statistics per hour gets the per-sample false-alarm
probability ``alpha = F / (n_tests n)``; its threshold is the chi^2 quantile
``chi2.isf(alpha, dof)``. By the union bound the expected number of false alarms in an
hour is then at most ``F`` whatever the correlation between samples, as long as the
statistics are chi^2 under no fault, which the estimator's consistency (NEES/NIS)
tests check. The fault-state test is conservative: a random-walk model that expects
the fault to move while it does not overstates P_f.

An alarm is any test over its threshold; an *episode* lasts from the first alarm to
``hold_s`` after the last one. :func:`detection_report` scores the episodes against the
scenario's fault windows: detection time and delay, false alarms per hour (episodes
starting outside every fault window), missed detections (windows without an episode).
Every alarm counts (issue 24): an episode that starts before the evaluation start is a
``false_alarms_before_evaluation``; the time the controller spends in fault mode
outside every fault window is ``fault_mode_without_fault_s``; each episode (alarm and
mode) is listed in the report.
"""

from __future__ import annotations

import math
from typing import Any, Iterable

_INF = math.inf


# -- chi^2 tail, exact for integer degrees of freedom ---------------------------------------

def chi2_sf(x: float, dof: int) -> float:
    """P(X > x) for X ~ chi^2(dof), integer dof >= 1 (closed form, no scipy; the
    Wilson-Hilferty approximation above 200 dof, where the series would overflow)."""
    if dof < 1 or int(dof) != dof:
        raise ValueError(f"dof: must be a positive integer, got {dof!r}")
    if x <= 0.0:
        return 1.0
    if dof > 200:  # Wilson-Hilferty: (X/k)^(1/3) ~ normal (rel. error ~1e-4 here)
        c = 2.0 / (9.0 * dof)
        z = ((x / dof) ** (1.0 / 3.0) - (1.0 - c)) / math.sqrt(c)
        return 0.5 * math.erfc(z / math.sqrt(2.0))
    h = 0.5 * x
    if dof % 2 == 0:  # e^-h sum_{i < k/2} h^i / i!
        term = total = 1.0
        for i in range(1, dof // 2):
            term *= h / i
            total += term
        return math.exp(-h) * total
    # odd: erfc(sqrt h) + e^-h sum_{i=1}^{(k-1)/2} h^(i-1/2) / Gamma(i+1/2)
    total = math.erfc(math.sqrt(h))
    term = math.sqrt(h) / math.gamma(1.5)
    s = 0.0
    for i in range(1, (dof - 1) // 2 + 1):
        if i > 1:
            term *= h / (i - 0.5)
        s += term
    return total + math.exp(-h) * s


def chi2_isf(alpha: float, dof: int) -> float:
    """The x with P(X > x) = alpha (bisection on :func:`chi2_sf`)."""
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha: must be in (0, 1), got {alpha!r}")
    lo, hi = 0.0, max(1.0, 2.0 * dof)
    while chi2_sf(hi, dof) > alpha:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_sf(mid, dof) > alpha:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


# -- calibration -----------------------------------------------------------------------------

class Calibration:
    """Per-test thresholds from the target rate and the sensor model."""

    def __init__(self, false_alarms_per_hour: float, gyro_rate_hz: float, pose_rate_hz: float,
                 fault_states: bool, outlier_probability: float = 0.0):
        if not false_alarms_per_hour > 0:
            raise ValueError(f"false_alarms_per_hour: must be > 0, got {false_alarms_per_hour!r}")
        self.target = false_alarms_per_hour
        tests: dict[str, tuple[float, int]] = {}
        if gyro_rate_hz > 0:
            tests["gyro"] = (gyro_rate_hz * 3600.0, 1)
        if pose_rate_hz > 0:
            tests["pose"] = (pose_rate_hz * 3600.0, 3)
        if fault_states and (gyro_rate_hz > 0 or pose_rate_hz > 0):
            tests["fault"] = ((gyro_rate_hz + pose_rate_hz) * 3600.0, 2)
        self.tests = tests
        share = false_alarms_per_hour / max(1, len(tests))
        self.alpha: dict[str, float] = {}
        self.threshold: dict[str, float] = {}
        self.pose_run = 1
        for name, (n, dof) in tests.items():
            budget = share / n
            if name == "pose" and outlier_probability > 0:
                # k in a row: n (p + alpha)^k <= share; give the outliers half of it
                p = outlier_probability
                k = 1
                while n * p ** k > 0.5 * share:
                    k += 1
                self.pose_run = k
                budget = min((share / n) ** (1.0 / k) - p, 0.5)  # > 0 by the choice of k
            self.alpha[name] = budget
            self.threshold[name] = chi2_isf(budget, dof)

    def as_dict(self) -> dict[str, Any]:
        return {"false_alarms_per_hour_target": self.target,
                "tests": {k: {"per_hour": n, "dof": d, "alpha": self.alpha[k],
                              "threshold": self.threshold[k]}
                          for k, (n, d) in self.tests.items()},
                "pose_run": self.pose_run}


def min_detectable_wheel_bias(threshold: float, innovation_var: float,
                              wheel_radius_m: float, half_track_m: float) -> float:
    """The smallest wheel-speed bias [rad/s] on one encoder that a single gyro sample
    flags. A bias b on one wheel moves the encoders' yaw rate by ``r b / (2 R)`` at once,
    while the nominal filter's fault states stay put (the no-fault hypothesis): the gyro
    innovation is shifted by that much, its NIS by ``(r b / 2R)^2 / S``, over the threshold
    when ``|b| > (2 R / r) sqrt(threshold S)``. A bias k times this gives a NIS k^2 times
    the threshold (plus noise): the margin of a given bias, by construction."""
    return (2.0 * half_track_m / wheel_radius_m) * math.sqrt(threshold * innovation_var)


def calibrate(spec: Any, sensors: Any, control_rate_hz: float) -> Calibration:
    """Thresholds for an estimator spec and a sensor model (ideal: the pose every tick)."""
    ideal = sensors is None or sensors.ideal
    gyro = 0.0 if ideal or sensors.gyro is None else sensors.gyro.rate_hz
    if ideal:
        pose, p_out = control_rate_hz, 0.0
    elif sensors.pose is None:
        pose, p_out = 0.0, 0.0
    else:
        pose, p_out = min(sensors.pose.rate_hz, control_rate_hz), sensors.pose.outlier_probability
        p_out = max(p_out, spec.outlier_probability_floor)
    return Calibration(spec.false_alarms_per_hour, gyro, pose, spec.fault_states, p_out)


# -- the running test ------------------------------------------------------------------------

class Detector:
    """Reads the estimator's statistics every tick; keeps alarm episodes."""

    __slots__ = ("cal", "h_gyro", "h_pose", "h_fault", "run", "hold", "_pose_hits",
                 "episodes", "_open", "_last_hit", "alarm", "first_by", "counts", "peak",
                 "n", "tail", "_tail_levels", "modes", "_mode_on", "_warm_until",
                 "_h_final")

    #: the tail check: how often each statistic exceeds its chi^2 quantile at these alpha
    TAIL_ALPHAS = (1e-2, 1e-3, 1e-4)

    def __init__(self, calibration: Calibration, hold_s: float = 0.5, warmup_s: float = 0.0,
                 margin: float = 1.0):
        self.cal = calibration
        th = calibration.threshold
        self.h_gyro = th.get("gyro", _INF)
        self.h_pose = th.get("pose", _INF)
        self.h_fault = th.get("fault", _INF)
        #: while the noise adaptation learns (adaptive_noise), the thresholds allow
        #: ``margin`` times the assumed sigma (statistics ``margin^2`` times larger)
        self._warm_until = warmup_s if warmup_s > 0.0 else -_INF
        self._h_final = (self.h_gyro, self.h_pose, self.h_fault)
        if warmup_s > 0.0:
            k = margin * margin
            self.h_gyro, self.h_pose, self.h_fault = (h * k for h in self._h_final)
        self.run = calibration.pose_run
        self.hold = hold_s
        self._pose_hits = 0
        #: [start, end, test that opened it]
        self.episodes: list[list[Any]] = []
        self._open: list[Any] | None = None
        self._last_hit = -_INF
        self.alarm = False
        self.first_by: str | None = None
        self.counts = {"gyro": 0, "pose": 0, "fault": 0}
        #: largest statistic seen, statistics produced, and exceedances of the tail levels
        self.peak = {"gyro": 0.0, "pose": 0.0, "fault": 0.0}
        self.n = {"gyro": 0, "pose": 0, "fault": 0}
        dofs = {"gyro": 1, "pose": 3, "fault": 2}
        self._tail_levels = {k: tuple(chi2_isf(a, d) for a in self.TAIL_ALPHAS)
                             for k, d in dofs.items()}
        self.tail = {k: [0] * len(self.TAIL_ALPHAS) for k in dofs}
        #: fault-mode episodes of the controller: [declared at, released at (inf: never)]
        self.modes: list[list[float]] = []
        self._mode_on = False

    def note_mode(self, t: float, fault_mode: bool) -> None:
        """The controller's mode after this tick (fault mode: compensating)."""
        if fault_mode is self._mode_on:
            return
        self._mode_on = fault_mode
        if fault_mode:
            self.modes.append([t, _INF])
        else:
            self.modes[-1][1] = t

    def _note(self, kind: str, x: float) -> None:
        self.n[kind] += 1
        if x > self.peak[kind]:
            self.peak[kind] = x
        lv = self._tail_levels[kind]
        if x > lv[0]:
            tl = self.tail[kind]
            for i, level in enumerate(lv):
                if x > level:
                    tl[i] += 1

    def update(self, t: float, est: Any) -> bool:
        """One tick: ``est`` is the :class:`~wmr_hil.sensing.estimator.PoseEstimator` after its step."""
        if t >= self._warm_until and self._warm_until > -_INF:
            self.h_gyro, self.h_pose, self.h_fault = self._h_final
            self._warm_until = -_INF
        hit = None
        g = est.gyro_nis
        if g is not None:
            self._note("gyro", g)
            if g > self.h_gyro:
                hit = "gyro"
        if est.pose_nis is not None or est.pose_rejected:
            if est.pose_nis is not None:
                self._note("pose", est.pose_nis)
            if est.pose_rejected or est.pose_nis > self.h_pose:
                self._pose_hits += 1
                if self._pose_hits >= self.run:
                    hit = hit or "pose"
            else:
                self._pose_hits = 0
        if (g is not None or est.pose_nis is not None) and est.fault_states:
            w = est.fault_wald()
            self._note("fault", w)
            if w > self.h_fault:
                hit = hit or "fault"
        if hit is not None:
            self.counts[hit] += 1
            self._last_hit = t
            if self._open is None:
                self._open = [t, t, hit]
                self.episodes.append(self._open)
            else:
                self._open[1] = t
        elif self._open is not None and t - self._last_hit > self.hold:
            self._open = None
        self.alarm = hit is not None
        return self.alarm


def tail_report(det: "Detector") -> dict[str, Any]:
    """Observed against expected exceedances of each statistic's chi^2 quantiles: the
    check that the statistics are chi^2 in the tail the calibration relies on."""
    out = {}
    for k, n in det.n.items():
        if n:
            out[k] = {"statistics": n, "peak": det.peak[k],
                      "threshold": {"gyro": det.h_gyro, "pose": det.h_pose,
                                    "fault": det.h_fault}[k],
                      "exceedances": [{"alpha": a, "expected": a * n, "observed": c}
                                      for a, c in zip(Detector.TAIL_ALPHAS, det.tail[k])]}
    return out


def fault_windows(faults: Iterable[Any]) -> list[tuple[float, float]]:
    """The [start, end) windows of the faults that count (not noise), merged."""
    spans = sorted((f.start_s, f.end_s) for f in faults if getattr(f, "kind", "") != "noise")
    merged: list[list[float]] = []
    for a, b in spans:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


#: episodes listed in a report (all are counted)
MAX_LISTED = 200


def _overlap(a: float, b: float, spans: list[tuple[float, float]]) -> float:
    """Length of [a, b) inside the union of the (disjoint, sorted) ``spans``."""
    return sum(max(0.0, min(b, hi) - max(a, lo)) for lo, hi in spans)


def detection_report(episodes: list[list[Any]], windows: list[tuple[float, float]],
                     t0_s: float, t_end_s: float, clear_s: float = 1.0,
                     modes: list[list[float]] | None = None) -> dict[str, Any]:
    """Score alarm episodes against fault windows over ``[t0_s, t_end_s]``.

    An episode that starts inside a window (or within ``clear_s`` after it, while the
    estimates settle) detects that window; one that starts elsewhere after ``t0_s`` is a
    false alarm, one before ``t0_s`` a false alarm before the evaluation (scored, not
    hidden). False alarms per hour are over the fault-free time observed. ``modes``: the
    controller's fault-mode episodes; their time outside every window (plus ``clear_s``)
    is the time in fault mode without a fault."""
    detect: list[float | None] = [None] * len(windows)
    false = early = 0
    listed = []
    for start, end, by in episodes:
        hit = False
        for i, (a, b) in enumerate(windows):
            if a <= start < min(b, t_end_s) or (b < _INF and b <= start < b + clear_s):
                hit = True
                if detect[i] is None and start < b and start >= t0_s:
                    detect[i] = start
                break
        if not hit:
            if start < t0_s:
                early += 1
            else:
                false += 1
        if len(listed) < MAX_LISTED:
            listed.append({"start_s": start, "end_s": end, "by": by,
                           "kind": "detection" if hit else "false_alarm"})
    busy = 0.0
    faulty = []
    for a, b in windows:
        hi_w = b + clear_s if b < _INF else _INF
        if faulty and a <= faulty[-1][1]:
            faulty[-1] = (faulty[-1][0], max(faulty[-1][1], hi_w))
        else:
            faulty.append((a, hi_w))
        lo, hi = max(a, t0_s), min(hi_w, t_end_s)
        if hi > lo:
            busy += hi - lo
    free_h = max(0.0, t_end_s - t0_s - busy) / 3600.0
    first = detect[0] if detect else None
    onset = windows[0][0] if windows else None
    out = {
        "fault_detection_time_s": first,
        "detection_delay_s": (first - onset) if first is not None else None,
        "detections": [{"onset_s": a, "detected_s": d,
                        "delay_s": (d - a) if d is not None else None}
                       for (a, _b), d in zip(windows, detect)],
        "missed_detections": sum(1 for d in detect if d is None),
        "false_alarms": false,
        "false_alarms_before_evaluation": early,
        "fault_free_hours": free_h,
        "false_alarms_per_hour": (false / free_h) if free_h > 0 else None,
        "alarm_episodes": listed,
        "alarm_episodes_total": len(episodes),
    }
    if modes is not None:
        spans = []
        idle = 0.0
        for a, b in modes:
            b_end = min(b, t_end_s)
            wrong = (b_end - a) - _overlap(a, b_end, faulty)
            idle += max(0.0, wrong)
            spans.append({"start_s": a, "end_s": b if b < _INF else None,
                          "without_fault_s": max(0.0, wrong)})
        out["fault_mode_episodes"] = spans
        out["fault_mode_without_fault_s"] = idle
    return out
