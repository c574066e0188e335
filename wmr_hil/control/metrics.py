"""Tracking and observer metrics, accumulated online (O(1) per tick, nothing stored)."""

from __future__ import annotations

import math


def _rms(sum_sq: float, n: int) -> float | None:
    return math.sqrt(sum_sq / n) if n else None


class MetricsAccumulator:
    """Per-tick errors -> the metrics of ``wmr-hil compare``.

    - ``rmse_*`` and ``max_position_error_m`` over the evaluation window
      ``[eval_start_s, eval_end_s]``;
    - ``rmse_position_after_fault_m`` from the fault onset to the end (None without fault);
    - observer: detection is the first tick at or after the onset where
      ``|dv_hat| > detect_dv_mps / margin`` or ``|domega_hat| > detect_domega_radps /
      margin``; the estimation RMS errors are taken from ``onset + observer_settle_s`` to the
      end, next to the RMS of the injected faults themselves over the same span.

    ``detect_dv_mps``, ``detect_domega_radps`` are the smallest losses the detector must
    catch; the observer's estimate of a constant fault converges to the fault itself (its
    discretisation is exact for one), so a threshold *equal* to them leaves a fault of
    exactly that size to rounding (the 0.5 rad/s encoder bias is Δω = r b / 2R = 0.05 rad/s
    exactly). With ``margin`` m such a fault settles at m times the threshold, and the
    first-order observer (gain k_FO) crosses it ln(m / (m - 1)) / k_FO after the onset
    (3.5 ms for m = 2, k_FO = 200/s). On ideal sensing the fault-free estimates stay below
    4e-7, and 1e-4 under the catalogue's non-velocity faults (docs/faults.md).
    """

    def __init__(self, eval_start_s: float, eval_end_s: float, fault_onset_s: float | None,
                 detect_dv_mps: float = 0.05, detect_domega_radps: float = 0.05,
                 observer_settle_s: float = 0.05, margin: float = 2.0):
        self.t0, self.t1 = eval_start_s, eval_end_s
        self.onset = fault_onset_s
        self._onset = math.inf if fault_onset_s is None else fault_onset_s
        self._score_from = self._onset + observer_settle_s
        self.thr_v, self.thr_w = detect_dv_mps / margin, detect_domega_radps / margin
        self.settle = observer_settle_s
        # running sums (plain floats: this is on the control tick)
        self.n = 0
        self.sx = self.sy = self.sth = self.sp = 0.0
        self.max_ep2 = 0.0
        self.n_after = 0
        self.sp_after = 0.0
        self.n_obs = 0
        self.s_ev = self.s_ew = self.s_tv = self.s_tw = 0.0
        self.detect_t: float | None = None
        self.false_alarm_t: float | None = None
        #: threshold alarms (rising edges) before the onset, after the evaluation start
        self.false_alarms = 0
        #: and before the evaluation start (scored apart: every alarm counts, issue 24)
        self.false_alarms_early = 0
        self._alarm = self._alarm_early = False
        self._last_t = 0.0
        self.ticks = 0

    def add(self, t: float, ex: float, ey: float, eth: float,
            dv_hat: float, dw_hat: float, dv_true: float, dw_true: float) -> None:
        self.ticks += 1
        ep2 = ex * ex + ey * ey
        if self.t0 <= t <= self.t1:
            self.n += 1
            self.sx += ex * ex
            self.sy += ey * ey
            self.sth += eth * eth
            self.sp += ep2
            if ep2 > self.max_ep2:
                self.max_ep2 = ep2
        if t < self._onset:
            self._last_t = t
            if t >= self.t0:
                alarm = abs(dv_hat) > self.thr_v or abs(dw_hat) > self.thr_w
                if alarm and not self._alarm:
                    self.false_alarms += 1
                    if self.false_alarm_t is None:
                        self.false_alarm_t = t
                self._alarm = alarm
            else:
                alarm = abs(dv_hat) > self.thr_v or abs(dw_hat) > self.thr_w
                if alarm and not self._alarm_early:
                    self.false_alarms_early += 1
                self._alarm_early = alarm
            return
        self.n_after += 1
        self.sp_after += ep2
        if self.detect_t is None and (abs(dv_hat) > self.thr_v or abs(dw_hat) > self.thr_w):
            self.detect_t = t
        if t >= self._score_from:
            self.n_obs += 1
            e = dv_hat - dv_true
            self.s_ev += e * e
            e = dw_hat - dw_true
            self.s_ew += e * e
            self.s_tv += dv_true * dv_true
            self.s_tw += dw_true * dw_true

    def _fa_rate(self) -> float | None:
        span = self._last_t - self.t0 if self.ticks else 0.0
        return self.false_alarms / (span / 3600.0) if span > 0 else None

    def controller_metrics(self) -> dict[str, float | None]:
        n = self.n
        return {
            "rmse_x_m": _rms(self.sx, n),
            "rmse_y_m": _rms(self.sy, n),
            "rmse_theta_rad": _rms(self.sth, n),
            "rmse_position_m": _rms(self.sp, n),
            "max_position_error_m": math.sqrt(self.max_ep2) if n else None,
            "rmse_position_after_fault_m": (_rms(self.sp_after, self.n_after)
                                            if self.onset is not None else None),
        }

    def observer_metrics(self) -> dict[str, float | None]:
        return {
            "fault_onset_s": self.onset,
            "fault_detection_time_s": self.detect_t,
            "detection_delay_s": (self.detect_t - self.onset) if self.detect_t is not None else None,
            "false_alarm_time_s": self.false_alarm_t,
            "false_alarms": self.false_alarms,
            "false_alarms_before_evaluation": self.false_alarms_early,
            "false_alarms_per_hour": self._fa_rate(),
            "missed_detections": (1 if self.detect_t is None else 0) if self.onset is not None else 0,
            "rmse_dv_estimate_mps": _rms(self.s_ev, self.n_obs),
            "rmse_domega_estimate_radps": _rms(self.s_ew, self.n_obs),
            "rms_dv_true_mps": _rms(self.s_tv, self.n_obs),
            "rms_domega_true_radps": _rms(self.s_tw, self.n_obs),
        }
