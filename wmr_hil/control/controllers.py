"""The three controllers of the paper as named compositions.

- ``pid``  : look-ahead outer law + baseline PID inner loop;
- ``ipid`` : look-ahead outer law + i-PID (model-free control, algebraic F_hat), no observer;
- ``ftc``  : the proposed controller: i-PID + fault observer, whose estimate raises the
             inner references, v_ref + Delta_v_hat, omega_ref + Delta_omega_hat.

A controller is pure: ``update(measurement, t_s, dt_s) -> (tau_left_nm, tau_right_nm)``;
time enters as ``t_s`` (the loop's time of the tick, which picks the reference) and
``dt_s``. No clock, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wmr_hil.control.inner import AlgebraicFEstimator, InnerLoop, InputMatrix
from wmr_hil.control.observer import FaultObserver
from wmr_hil.control.outer import LookAheadTracker
from wmr_hil.control.params import RobotParams
from wmr_hil.control.signals import Measurement
from wmr_hil.control.trajectories import RefSample, Trajectory

CONTROLLER_NAMES = ("pid", "ipid", "ftc")

_cos, _sin = math.cos, math.sin


@dataclass(frozen=True)
class ControllerSpec:
    """Settings of one controller (configs/controllers.toml)."""

    name: str
    model_free: bool
    observer: bool
    k1: float
    k2: float
    lookahead_m: float
    gains: dict[str, float]
    k_fo: float = 200.0
    estimator_window_s: float = 0.02
    v_max_mps: float = float("inf")
    omega_max_radps: float = float("inf")
    #: the robot model the controller believes (nominal A of eq. 17)
    model: RobotParams = field(default_factory=RobotParams)
    #: where Delta_v_hat, Delta_omega_hat come from: "" (the observer if ``observer``,
    #: else none), "observer", "estimator" (the state estimator's fault states) or
    #: "truth" (the oracle); see wmr_hil/sensing/fused.py
    fault_estimate: str = ""
    #: compensate only once the detector declared a fault (fused controllers)
    gated: bool = False
    #: feed the compensation's rate into the inner loop's y_d' (fused controllers)
    rate_feedforward: bool = False
    rate_filter_s: float = 0.0

    @property
    def source(self) -> str:
        return self.fault_estimate or ("observer" if self.observer else "none")


class Controller:
    """Outer law + inner loop (+ observer). Last values kept for recording."""

    __slots__ = ("spec", "traj", "outer", "inner", "obs", "ref", "v_cmd", "w_cmd",
                 "v_ref", "w_ref", "dv_hat", "dw_hat", "tau_l", "tau_r",
                 "_mt", "_pose", "_meas_pose", "_obs_t", "stale_ticks", "_sample")

    def __init__(self, spec: ControllerSpec, trajectory: Trajectory, dt_s: float):
        self.spec = spec
        self.traj = trajectory
        self._sample = trajectory.sampler()
        self.outer = LookAheadTracker(spec.k1, spec.k2, spec.lookahead_m,
                                      spec.v_max_mps, spec.omega_max_radps)
        m = spec.model
        A = InputMatrix(m.mass_kg, m.inertia_kgm2, m.wheel_radius_m, m.half_track_m,
                        m.tau_max_nm)
        est = None
        if spec.model_free:
            est = AlgebraicFEstimator(max(2, round(spec.estimator_window_s / dt_s)), dt_s)
        self.inner = InnerLoop(A, spec.gains, spec.model_free, est)
        self.obs = FaultObserver(spec.k_fo) if spec.observer else None
        self.ref: RefSample | None = None
        self.v_cmd = self.w_cmd = self.v_ref = self.w_ref = 0.0
        self.dv_hat = self.dw_hat = 0.0
        self.tau_l = self.tau_r = 0.0
        self._mt = -math.inf          # time stamp of the last accepted measurement
        self._pose: tuple[float, float, float] | None = None       # pose in use (maybe dead-reckoned)
        self._meas_pose: tuple[float, float, float] | None = None  # last pose as measured
        self._obs_t = 0.0             # time of the observer's last update
        self.stale_ticks = 0

    def update(self, m: Measurement, t: float, dt: float) -> tuple[float, float]:
        """One tick: the measurement at ``t`` -> (tau_left_nm, tau_right_nm).

        The trajectory's reference, then (on a fresh pose) the observer's fault estimate
        or (on a stale or out-of-order one) the pose dead-reckoned from the last accepted
        one; the outer law on that pose; the compensated references (eq. 11) into the
        inner loop. The parts' arithmetic lives in the parts, once."""
        ref = self._sample(t)
        self.ref = ref
        t_m = m[0]; x = m[1]; y = m[2]; th = m[3]; v = m[4]; w = m[5]
        dv = self.dv_hat
        dw = self.dw_hat
        fresh = t_m > self._mt
        if fresh:
            self._mt = t_m
            # a pose identical to the last measured one while the wheels turn was not
            # updated (a localisation dropout held its value): treat the pose as stale
            mp = self._meas_pose
            if mp is not None and x == mp[0] and y == mp[1] and th == mp[2] \
                    and (v != 0.0 or w != 0.0):
                fresh = False
            else:
                self._meas_pose = mp = (x, y, th)
        if fresh:
            c = _cos(th)
            s = _sin(th)
            self._pose = mp
            obs = self.obs
            if obs is not None:
                dv, dw = obs.update(x, y, th, ref, v, w, t - self._obs_t if obs.started else dt,
                                    c, s)
                self._obs_t = t
        else:
            # stale or out-of-order sample: dead-reckon the pose from the last accepted
            # one with the wheel velocities less the estimated faults; the observer holds
            self.stale_ticks += 1
            pose = self._pose
            px, py, pth = pose if pose is not None else (x, y, th)
            vp, wp = v - dv, w - dw
            x = px + vp * _cos(pth) * dt
            y = py + vp * _sin(pth) * dt
            th = pth + wp * dt
            self._pose = (x, y, th)
            c = _cos(th)
            s = _sin(th)
        v_cmd, w_cmd, v_cmd_d, w_cmd_d = self.outer.update(x, y, th, ref, v - dv, w - dw, c, s)
        # compensation: the wheels must turn faster by the estimated loss (eq. 11)
        v_ref = v_cmd + dv
        w_ref = w_cmd + dw
        tl, tr = self.inner.update(v_ref, w_ref, v_cmd_d, w_cmd_d, v, w, dt)
        # kept for recording (pairs: no tuple is built)
        self.v_cmd, self.w_cmd = v_cmd, w_cmd
        self.v_ref, self.w_ref = v_ref, w_ref
        self.dv_hat, self.dw_hat = dv, dw
        self.tau_l, self.tau_r = tl, tr
        return tl, tr
