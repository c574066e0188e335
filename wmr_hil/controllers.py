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

from .inner import AlgebraicFEstimator, InnerLoop, InputMatrix
from .observer import FaultObserver
from .outer import LookAheadTracker
from .params import RobotParams
from .signals import Measurement
from .trajectories import RefSample, Trajectory

CONTROLLER_NAMES = ("pid", "ipid", "ftc")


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
    #: "truth" (the oracle); see wmr_hil/fused.py
    fault_estimate: str = ""
    #: compensate only once the detector declared a fault (fused controllers)
    gated: bool = False
    #: feed the compensation's rate into the inner loop's y_d' (fused controllers)
    rate_feedforward: bool = False
    rate_filter_s: float = 0.0

    @property
    def source(self) -> str:
        return self.fault_estimate or ("observer" if self.observer else "none")

    @property
    def needs_estimator(self) -> bool:
        """Runs on the state estimator even with ideal sensing."""
        return self.source in ("estimator", "truth")


class Controller:
    """Outer law + inner loop (+ observer). Last values kept for recording."""

    __slots__ = ("spec", "traj", "outer", "inner", "obs", "ref", "v_cmd", "w_cmd",
                 "v_ref", "w_ref", "dv_hat", "dw_hat", "tau_l", "tau_r",
                 "_mt", "_pose", "_meas_pose", "_obs_t", "stale_ticks")

    def __init__(self, spec: ControllerSpec, trajectory: Trajectory, dt_s: float):
        self.spec = spec
        self.traj = trajectory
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
        ref = self.traj.sample(t)
        self.ref = ref
        x, y, th, v, w = m.x_m, m.y_m, m.theta_rad, m.v_mps, m.omega_radps
        dv, dw = self.dv_hat, self.dw_hat
        fresh = m.t_s > self._mt
        pose = self._pose
        if fresh:
            self._mt = m.t_s
            # a pose identical to the last measured one while the wheels turn was not
            # updated (a localisation dropout held its value): treat the pose as stale
            mp = self._meas_pose
            if mp is not None and x == mp[0] and y == mp[1] and th == mp[2] \
                    and (v != 0.0 or w != 0.0):
                fresh = False
            else:
                self._meas_pose = (x, y, th)
        c = math.cos(th)
        s = math.sin(th)
        if fresh:
            self._pose = (x, y, th)
            obs = self.obs
            if obs is not None:
                dv, dw = obs.update(x, y, th, ref, v, w, t - self._obs_t if obs.started else dt,
                                    c, s)
                self._obs_t = t
        else:
            # stale or out-of-order sample: dead-reckon the pose from the last accepted
            # one with the wheel velocities less the estimated faults; the observer holds
            self.stale_ticks += 1
            px, py, pth = pose if pose is not None else (x, y, th)
            vp, wp = v - dv, w - dw
            x = px + vp * math.cos(pth) * dt
            y = py + vp * math.sin(pth) * dt
            th = pth + wp * dt
            self._pose = (x, y, th)
            c = math.cos(th)
            s = math.sin(th)
        v_cmd, w_cmd, v_cmd_d, w_cmd_d = self.outer.update(x, y, th, ref, v - dv, w - dw, c, s)
        # compensation: the wheels must turn faster by the estimated loss (eq. 11)
        v_ref = v_cmd + dv
        w_ref = w_cmd + dw
        tl, tr = self.inner.update(v_ref, w_ref, v_cmd_d, w_cmd_d, v, w, dt)
        self.v_cmd, self.w_cmd, self.v_ref, self.w_ref = v_cmd, w_cmd, v_ref, w_ref
        self.dv_hat, self.dw_hat = dv, dw
        self.tau_l, self.tau_r = tl, tr
        return tl, tr


def make_controller(spec: ControllerSpec, trajectory: Trajectory, dt_s: float) -> Controller:
    return Controller(spec, trajectory, dt_s)
