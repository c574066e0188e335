"""Controllers on estimated state: the state estimator in front of the paper's structure.

With real sensing (a ``[sensors]`` table other than ``ideal``) every controller of a
comparison gets the same estimator, so the baselines see the same estimated pose:

    readings -> PoseEstimator -> pose (x, y, theta) -> look-ahead outer law -> inner loop
                               \\-> Delta_v_hat, Delta_omega_hat (``fault_source``)

``fault_source`` (configs/controllers.toml, ``fault_estimate``):

- ``none``: no compensation (``pid``, ``ipid``);
- ``observer``: the paper's fault observer (eq. 24) fed with the estimated pose
  (``ftc``, and the noise-tuned ``ftc_obs``);
- ``estimator``: the estimator's augmented fault states (``ftc_ekf``);
- ``truth``: the true fault, through the :class:`~wmr_hil.control.oracle.TruthHandle` only the
  oracle is given (``oracle``).

``rate_feedforward`` adds the compensation's own rate to the inner loop's reference
derivative (eq. 18's y_d' for y_d = v_cmd + Delta_v_hat), from a first-order filtered
difference of the estimate (time constant ``rate_filter_s``).
A controller that estimates faults also runs the statistical detector on the
estimator's innovations (:mod:`wmr_hil.sensing.detection`).
"""

from __future__ import annotations

import math
from typing import Any

from wmr_hil.control.controllers import Controller, ControllerSpec
from wmr_hil.control.kinematics import body_from_wheels
from wmr_hil.sensing.detection import Detector, calibrate
from wmr_hil.sensing.estimator import EstimatorSpec, PoseEstimator
from wmr_hil.control.trajectories import Trajectory


class _EstimatorFaults:
    """The estimator's fault states behind the observer's interface."""

    __slots__ = ("est", "started")

    def __init__(self, est: PoseEstimator):
        self.est = est
        self.started = True

    def update(self, *_a: Any) -> tuple[float, float]:
        return self.est.dv, self.est.dw


class FusedController(Controller):
    """Estimator + outer law + inner loop (+ a fault estimate). Pure, like Controller."""

    __slots__ = ("est", "detector", "source", "ff", "_rf", "_rate_v", "_rate_w",
                 "_dv_prev", "_dw_prev", "truth", "x_est", "y_est", "th_est", "_pin",
                 "_calm_since", "report_detection", "truth_lag_k", "_lag_v", "_lag_w")

    def __init__(self, spec: ControllerSpec, trajectory: Trajectory, dt_s: float,
                 estimator: PoseEstimator | None, detector: Detector | None = None,
                 truth: Any = None):
        super().__init__(spec, trajectory, dt_s)
        self.est = estimator
        self.source = spec.source
        self.truth = None
        if self.source == "truth":
            if truth is None:
                raise ValueError(f"controller '{spec.name}': fault_estimate 'truth' needs the "
                                 "runner's truth handle (only the oracle gets one)")
            self.truth = truth
        elif truth is not None:
            raise ValueError(f"controller '{spec.name}': only an oracle takes the truth handle")
        if self.source == "estimator":
            if estimator is None or not estimator.fault_states:
                raise ValueError(f"controller '{spec.name}': fault_estimate 'estimator' needs "
                                 "the estimator's fault states ([estimator] fault_states = true)")
            self.obs = _EstimatorFaults(estimator)
        elif self.source != "observer":
            self.obs = None
        #: every controller's estimator runs the detector (it drives the estimator's
        #: modes, so the baselines get the same estimate); only those that estimate
        #: faults report it
        self.detector = detector
        self.report_detection = self.source in ("observer", "estimator")
        self._calm_since = None
        self.ff = spec.rate_feedforward
        self._rf = spec.rate_filter_s
        self._rate_v = self._rate_w = 0.0
        self._dv_prev = self._dw_prev = None
        self.x_est = self.y_est = self.th_est = 0.0
        self._pin = (0.0, 0.0)
        #: studies only (wmr_hil/cli/studies.py): the oracle's fault through a first-order
        #: lag with this eigenvalue [1/s], as the paper's observer would see it; 0: none
        self.truth_lag_k = 0.0
        self._lag_v = self._lag_w = 0.0

    def update(self, m: Any, t: float, dt: float) -> tuple[float, float]:
        ref = self.traj.sample(t)
        self.ref = ref
        est = self.est
        truth = self.truth
        v, w = m.v_mps, m.omega_radps
        pin = None
        if truth is not None:
            v, w = self._oracle_inputs(m, v, w)
            pin = self._pin  # the true loss over the tick just ended
        if est is not None:
            x, y, th = est.step(m, t, dt, pin)
        else:  # ideal sensing (the oracle): the measured pose is the true pose
            x, y, th = m.x_m, m.y_m, m.theta_rad
        self.x_est, self.y_est, self.th_est = x, y, th
        c = math.cos(th)
        s = math.sin(th)
        obs = self.obs
        if truth is not None:
            dv = truth.plant("v_loss_frac") * v
            dw = truth.plant("omega_loss_frac") * w
            self._pin = (dv, dw)
            if self.truth_lag_k > 0.0:
                g = 1.0 - math.exp(-self.truth_lag_k * dt)
                self._lag_v += g * (dv - self._lag_v)
                self._lag_w += g * (dw - self._lag_w)
                dv, dw = self._lag_v, self._lag_w
        elif obs is not None:
            dv, dw = obs.update(x, y, th, ref, v, w, t - self._obs_t if obs.started else dt,
                                c, s)
            self._obs_t = t
        else:
            dv = dw = 0.0
        det = self.detector
        if det is not None:
            det.update(t, est)
            if det.alarm:
                est.declare_fault()
                self._calm_since = None
            elif est.fault_mode:
                if est.fault_wald() < est.spec.release_chi2:
                    if self._calm_since is None:
                        self._calm_since = t
                    elif t - self._calm_since >= est.spec.release_s:
                        est.clear_fault()
                else:
                    self._calm_since = None
            det.note_mode(t, est.fault_mode)
            if self.spec.gated and not est.fault_mode:
                dv = dw = 0.0  # detect, then compensate
        v_cmd, w_cmd, v_cmd_d, w_cmd_d = self.outer.update(x, y, th, ref, v - dv, w - dw, c, s)
        if self.ff:
            if self._dv_prev is not None and dt > 0.0:
                g = dt / (self._rf + dt) if self._rf > 0.0 else 1.0
                self._rate_v += g * ((dv - self._dv_prev) / dt - self._rate_v)
                self._rate_w += g * ((dw - self._dw_prev) / dt - self._rate_w)
            self._dv_prev, self._dw_prev = dv, dw
            v_cmd_d += self._rate_v
            w_cmd_d += self._rate_w
        v_ref = v_cmd + dv
        w_ref = w_cmd + dw
        tl, tr = self.inner.update(v_ref, w_ref, v_cmd_d, w_cmd_d, v, w, dt)
        if truth is not None:
            tl, tr = self._oracle_torques(tl, tr, v, w)
        self.v_cmd, self.w_cmd, self.v_ref, self.w_ref = v_cmd, w_cmd, v_ref, w_ref
        self.dv_hat, self.dw_hat = dv, dw
        self.tau_l, self.tau_r = tl, tr
        return tl, tr

    # -- the oracle's use of the truth ----------------------------------------------------

    def _oracle_inputs(self, m: Any, v: float, w: float) -> tuple[float, float]:
        """Remove known sensor biases; set the inner loop's A to the true mass/inertia."""
        truth = self.truth
        bias = truth.sensor_bias()
        if bias:
            model = self.spec.model
            v, w = body_from_wheels(m.wheel_left_radps - bias.get("wheel_left_radps", 0.0),
                                    m.wheel_right_radps - bias.get("wheel_right_radps", 0.0),
                                    model.wheel_radius_m, model.half_track_m)
            v -= bias.get("v_mps", 0.0)
            w -= bias.get("omega_radps", 0.0)
        A = self.inner.A
        rb = truth.robot
        A.m = rb.mass_kg + truth.plant("delta_mass_kg")
        A.I = rb.inertia_kgm2 + truth.plant("delta_inertia_kgm2")
        return v, w

    def _oracle_torques(self, tl: float, tr: float, v: float, w: float) -> tuple[float, float]:
        """Undo the known actuator faults (loss of effectiveness, bias), clip. Friction is
        left to the i-PID's F_hat, as for the others: measured, adding the known friction
        as a feed-forward made the oracle 8 % worse on case1_realistic (the motor lag)."""
        (el, er), (bl, br) = self.truth.actuator()
        tl = (tl - bl) / el if el > 1e-3 else tl
        tr = (tr - br) / er if er > 1e-3 else tr
        tm = self.inner.A.tau_max
        return max(-tm, min(tm, tl)), max(-tm, min(tm, tr))


def make_fused(spec: ControllerSpec, trajectory: Trajectory, dt_s: float,
               est_spec: EstimatorSpec, sensors: Any, initial: Any,
               truth: Any = None, assumed: Any = None) -> FusedController:
    """A fused controller with its own estimator (and detector, if it estimates faults).
    ``sensors``: the simulated sensors; ``assumed``: the sensor model the estimator and
    detector are given ([sensors.model]; default: the simulated ones). The oracle's
    estimator is told the true faults and the true sensors instead (a drifting gyro's
    bias it estimates, as the others do)."""
    known_bias = None
    model = sensors if assumed is None else assumed
    if spec.source == "truth":
        from dataclasses import replace
        est_spec = replace(est_spec, fault_states=False, calibrate=False)
        model = sensors
        g = getattr(sensors, "gyro", None)
        if g is None or not g.bias_walk_radps_per_sqrt_s > 0:
            known_bias = truth.gyro_bias_radps if truth is not None else 0.0
    if est_spec.calibrate and spec.source != "truth":
        from wmr_hil.sensing.calibration import CalibratingEstimator
        est = CalibratingEstimator(est_spec, model, spec.model, dt_s, initial, known_bias)
    else:
        est = PoseEstimator(est_spec, model, spec.model, dt_s, initial, known_bias)
    det = None
    if spec.source != "truth":
        warm = est_spec.adapt_window_s if est_spec.adaptive_noise else 0.0
        det = Detector(calibrate(est_spec, model, 1.0 / dt_s), warmup_s=warm,
                       margin=est_spec.noise_margin)
    return FusedController(spec, trajectory, dt_s, est, det, truth)
