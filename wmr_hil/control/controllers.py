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

_cos, _sin, _exp = math.cos, math.sin, math.exp
_PI = math.pi
_TWO_PI = 2.0 * math.pi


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

    @property
    def needs_estimator(self) -> bool:
        """Runs on the state estimator even with ideal sensing."""
        return self.source in ("estimator", "truth")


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

        The composition of :meth:`update_composed` (outer law, observer, inner loop and
        its F estimator) written out flat, on locals, for the tick's path: the same
        arithmetic in the same order, so the same floats to the bit (tests/test_tick_fastpath.py
        runs both on whole runs); only the calls, the tuples between them and the
        attribute look-ups are gone. The estimator's fill-up (its first N ticks) and its
        periodic resync still go through its own methods. A part replaced by an object of
        another class (a test's stand-in observer, say) takes the composed path."""
        obs = self.obs
        if (obs is not None and obs.__class__ is not FaultObserver) \
                or self.outer.__class__ is not LookAheadTracker or self.inner.__class__ is not InnerLoop:
            return self.update_composed(m, t, dt)
        ref = self._sample(t)
        self.ref = ref
        t_m = m[0]; x = m[1]; y = m[2]; th = m[3]; v = m[4]; w = m[5]
        dv = self.dv_hat
        dw = self.dw_hat
        fresh = t_m > self._mt
        if fresh:
            self._mt = t_m
            mp = self._meas_pose
            if mp is not None and x == mp[0] and y == mp[1] and th == mp[2] \
                    and (v != 0.0 or w != 0.0):
                fresh = False
            else:
                self._meas_pose = mp = (x, y, th)
        rx, ry, rth, rxd, ryd, rxdd, rydd, rv, rw, rwd = ref
        if fresh:
            c = _cos(th)
            s = _sin(th)
            self._pose = mp
            if obs is not None:
                h = t - self._obs_t if obs.started else dt
                dx = rx - x
                dy = ry - y
                xe = c * dx + s * dy
                ye = -s * dx + c * dy
                te = (rth - th + _PI) % _TWO_PI - _PI
                rate_x = rv * _cos(te) - v + ye * w
                rate_t = rw - w
                if obs.started:
                    if h != obs._gain_dt:
                        obs._gain_dt = h
                        obs._gain = 1.0 - _exp(-obs.k * h)
                    g = obs._gain
                    dv = obs.dv
                    dw = obs.dw
                    res_x = (xe - obs.xe) / h - 0.5 * (rate_x + obs.rate_x) - (dv - obs.ye * dw)
                    res_t = (te - obs.te + _PI) % _TWO_PI - _PI
                    res_t = res_t / h - 0.5 * (rate_t + obs.rate_t) - dw
                    obs.dv = dv = dv + g * res_x
                    obs.dw = dw = dw + g * res_t
                else:
                    dv = obs.dv
                    dw = obs.dw
                obs.started = True
                obs.xe = xe
                obs.ye = ye
                obs.te = te
                obs.rate_x = rate_x
                obs.rate_t = rate_t
                self._obs_t = t
        else:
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
        # outer law (LookAheadTracker.update)
        o = self.outer
        dl = o.dl
        k1 = o.k1
        k2 = o.k2
        cd = _cos(rth)
        sd = _sin(rth)
        x1d = rx + dl * cd
        y1d = ry + dl * sd
        x1d_d = rxd - dl * sd * rw
        y1d_d = ryd + dl * cd * rw
        x1d_dd = rxdd - dl * (cd * rw * rw + sd * rwd)
        y1d_dd = rydd + dl * (cd * rwd - sd * rw * rw)
        e1x = x1d - (x + dl * c)
        e1y = y1d - (y + dl * s)
        o.e1x = e1x
        o.e1y = e1y
        u1 = x1d_d + k1 * e1x
        u2 = y1d_d + k2 * e1y
        v_cmd = c * u1 + s * u2
        w_cmd = (c * u2 - s * u1) / dl
        vp = v - dv
        wp = w - dw
        x1_d = vp * c - dl * s * wp
        y1_d = vp * s + dl * c * wp
        u1_d = x1d_dd + k1 * (x1d_d - x1_d)
        u2_d = y1d_dd + k2 * (y1d_d - y1_d)
        v_cmd_d = c * u1_d + s * u2_d + wp * (c * u2 - s * u1)
        w_cmd_d = (c * u2_d - s * u1_d - wp * (c * u1 + s * u2)) / dl
        vm = o.v_max
        if v_cmd > vm:
            v_cmd, v_cmd_d = vm, 0.0
        elif v_cmd < -vm:
            v_cmd, v_cmd_d = -vm, 0.0
        wm = o.w_max
        if w_cmd > wm:
            w_cmd, w_cmd_d = wm, 0.0
        elif w_cmd < -wm:
            w_cmd, w_cmd_d = -wm, 0.0
        v_ref = v_cmd + dv
        w_ref = w_cmd + dw
        # inner loop (InnerLoop.update)
        inn = self.inner
        e_v = v_ref - v
        e_w = w_ref - w
        if inn.first:
            de_v = de_w = 0.0
            inn.first = False
        else:
            de_v = (e_v - inn.e_v_prev) / dt
            de_w = (e_w - inn.e_w_prev) / dt
        inn.e_v_prev = e_v
        inn.e_w_prev = e_w
        a_v = inn.kp_v * e_v + inn.ki_v * inn.int_v + inn.kd_v * de_v
        a_w = inn.kp_w * e_w + inn.ki_w * inn.int_w + inn.kd_w * de_w
        est = inn.est
        mf = inn.model_free
        if mf:
            N = est.N
            if est.n_y <= N:
                est.push_y((v, w))
            else:
                head = est.head_y
                P0 = est.P0
                P1 = est.P1
                ya, yb = est.ys
                p0 = P0[0] - ya[head]
                P1[0] = P1[0] - p0 + N * v
                P0[0] = p0 + v
                ya[head] = v
                p0 = P0[1] - yb[head]
                P1[1] = P1[1] - p0 + N * w
                P0[1] = p0 + w
                yb[head] = w
                est.head_y = head + 1 if head < N else 0
            if est.n_y > N and est.n_w >= N:
                hy = est.head_y
                cy = est._cy
                cw = est._cw
                P0 = est.P0
                P1 = est.P1
                Q0 = est.Q0
                Q1 = est.Q1
                Q2 = est.Q2
                ya, yb = est.ys
                inv_h = 1.0 / est.h
                sc = est._scale
                n1 = N - 1
                F_v = sc * ((N * P0[0] - 2.0 * P1[0] + cy * (ya[hy - 1] - ya[hy])) * inv_h
                            - Q2[0] + n1 * Q1[0] + cw * Q0[0])
                F_w = sc * ((N * P0[1] - 2.0 * P1[1] + cy * (yb[hy - 1] - yb[hy])) * inv_h
                            - Q2[1] + n1 * Q1[1] + cw * Q0[1])
            else:
                F_v = F_w = 0.0
            inn.F_v = F_v
            inn.F_w = F_w
            a_v += v_cmd_d - F_v
            a_w += w_cmd_d - F_w
        A = inn.A
        r = A.r
        R = A.R
        mm = A.m
        II = A.I
        tm = A.tau_max
        sv = 0.5 * r * mm * a_v
        sw = 0.5 * r * II * a_w / R
        tl = sv + sw
        tr = sv - sw
        if tl > tm:
            tl = tm
        elif tl < -tm:
            tl = -tm
        if tr > tm:
            tr = tm
        elif tr < -tm:
            tr = -tm
        av_ach = (tl + tr) / (r * mm)
        aw_ach = R * (tl - tr) / (r * II)
        inn.a_v = a_v
        inn.a_w = a_w
        ex_v = a_v - av_ach
        if not (ex_v * e_v > 0.0 and abs(ex_v) > 1e-12):
            inn.int_v += e_v * dt
        ex_w = a_w - aw_ach
        if not (ex_w * e_w > 0.0 and abs(ex_w) > 1e-12):
            inn.int_w += e_w * dt
        if mf:
            N = est.N
            if est.n_w < N:
                est.push_w((av_ach, aw_ach))
            else:
                head = est.head_w
                n1 = N - 1
                Q0 = est.Q0
                Q1 = est.Q1
                Q2 = est.Q2
                wa, wb = est.ws
                q0 = Q0[0] - wa[head]
                q1 = Q1[0]
                Q2[0] = Q2[0] - 2.0 * q1 + q0 + n1 * n1 * av_ach
                Q1[0] = q1 - q0 + n1 * av_ach
                Q0[0] = q0 + av_ach
                wa[head] = av_ach
                q0 = Q0[1] - wb[head]
                q1 = Q1[1]
                Q2[1] = Q2[1] - 2.0 * q1 + q0 + n1 * n1 * aw_ach
                Q1[1] = q1 - q0 + n1 * aw_ach
                Q0[1] = q0 + aw_ach
                wb[head] = aw_ach
                est.head_w = head + 1 if head < n1 else 0
                est.ticks += 1
                if est.ticks % est._resync == 0:
                    est._recompute()
        self.v_cmd = v_cmd
        self.w_cmd = w_cmd
        self.v_ref = v_ref
        self.w_ref = w_ref
        self.dv_hat = dv
        self.dw_hat = dw
        self.tau_l = tl
        self.tau_r = tr
        return tl, tr

    def update_composed(self, m: Measurement, t: float, dt: float) -> tuple[float, float]:
        """The tick as the composition of the parts (trajectory sample, observer, outer
        law, inner loop): what :meth:`update` computes, kept as its specification."""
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
